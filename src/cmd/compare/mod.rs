//! phongrt compare: another renderer's image judged against a phongrt reference.

pub mod flip;
