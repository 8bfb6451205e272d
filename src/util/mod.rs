//! Small utilities below everything else: file and memory guards, the thread pool (rayon's only
//! user), progress bars (indicatif's), the interrupt flag (ctrlc's), output staging and temporary
//! names, plotting (plotters').

pub mod cpu;
pub mod hash;
pub mod interrupt;
pub mod limits;
pub mod outputs;
pub mod parallel;
pub mod plot;
pub mod ui;
