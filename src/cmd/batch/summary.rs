//! The summary of a batch: one [`Record`] per item, printed as a table on stdout and written as
//! OUTDIR/summary.json and summary.csv (per shard of N > 1: summary.shard-K-of-N.json and .csv);
//! `phongrt summary` joins the shards' JSON files into one ([`crate::cmd::batch::join`]).
//!
//! The records are serde types: serde_json writes and reads the JSON, the `csv` crate (its only user)
//! writes the CSV. summary.json keeps one item per line: the top object and its `items` list are
//! broken into lines, everything inside them stays on one line, and numbers with a fraction
//! (seconds, Mrays/s) have six decimals (`Layout`). The joined summary is serde_json's pretty
//! layout with keys in name order.

use std::io;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::cmd::batch::tiles::TileGrid;
use crate::cmd::batch::worklist::Shard;
use crate::render::Region;

/// Status of one item in the summary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    Rendered,
    Skipped,
    Failed,
    Interrupted,
    NotStarted,
}

impl Status {
    /// Every status, in the order counts list them.
    pub const ALL: [Status; 5] = [
        Status::Rendered,
        Status::Skipped,
        Status::Failed,
        Status::Interrupted,
        Status::NotStarted,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Status::Rendered => "rendered",
            Status::Skipped => "skipped",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
            Status::NotStarted => "not-started",
        }
    }
}

/// Items by status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub rendered: u64,
    pub skipped: u64,
    pub failed: u64,
    pub interrupted: u64,
    #[serde(rename = "not-started")]
    pub not_started: u64,
}

impl Counts {
    pub fn of(statuses: impl IntoIterator<Item = Status>) -> Counts {
        let mut c = Counts::default();
        for s in statuses {
            *c.slot(s) += 1;
        }
        c
    }

    pub fn get(&self, s: Status) -> u64 {
        let mut c = *self;
        *c.slot(s)
    }

    fn slot(&mut self, s: Status) -> &mut u64 {
        match s {
            Status::Rendered => &mut self.rendered,
            Status::Skipped => &mut self.skipped,
            Status::Failed => &mut self.failed,
            Status::Interrupted => &mut self.interrupted,
            Status::NotStarted => &mut self.not_started,
        }
    }
}

/// A tile's rectangle in its image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tile {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl From<Region> for Tile {
    fn from(r: Region) -> Tile {
        Tile {
            x: r.x0,
            y: r.y0,
            width: r.width,
            height: r.height,
        }
    }
}

/// One row of the summary (fields in summary.json's order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub scene: String,
    pub output: String,
    pub status: Status,
    /// Full image size and samples, once the scene file was read.
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub samples: Option<u32>,
    pub tile: Option<Tile>,
    /// Wall time of the item: load, build, render and write.
    pub seconds: f64,
    pub rays: u64,
    /// Rays per second of the render itself (not load or write), in millions.
    pub mrays_per_s: Option<f64>,
    /// Pixels whose R, G, B or A came out infinite or NaN.
    pub nonfinite_pixels: u64,
    pub hash: Option<String>,
    pub error: Option<String>,
}

impl Record {
    /// A record of an item that has not (yet) been read.
    pub fn blank(scene: &Path, output: &Path, status: Status) -> Record {
        Record {
            scene: scene.display().to_string(),
            output: output.display().to_string(),
            status,
            width: None,
            height: None,
            samples: None,
            tile: None,
            seconds: 0.0,
            rays: 0,
            mrays_per_s: None,
            nonfinite_pixels: 0,
            hash: None,
            error: None,
        }
    }

    /// `320x240`, or for a tile `160x120+160+0 of 320x240`; `-` before the scene was read.
    fn resolution(&self) -> String {
        match (self.width, self.height, self.tile) {
            (Some(w), Some(h), None) => format!("{w}x{h}"),
            (Some(w), Some(h), Some(t)) => {
                format!("{}x{}+{}+{} of {w}x{h}", t.width, t.height, t.x, t.y)
            }
            _ => "-".to_string(),
        }
    }

    /// The progress line of a finished item.
    pub fn describe(&self) -> String {
        if self.status == Status::Failed {
            return format!(
                "{}: failed: {}",
                self.scene,
                self.error.as_deref().unwrap_or("unknown error")
            );
        }
        let mut s = format!("{}: {} {}", self.scene, self.status.name(), self.output);
        if let (Some(_), Some(spp)) = (self.width, self.samples) {
            s += &format!(" ({}, {spp} spp, {:.2} s", self.resolution(), self.seconds);
            if let Some(m) = self.mrays_per_s {
                s += &format!(", {m:.2} Mrays/s");
            }
            s += ")";
            if self.nonfinite_pixels > 0 {
                s += &format!(
                    "; warning: {} pixels are infinite or NaN",
                    self.nonfinite_pixels
                );
            }
        }
        s
    }
}

/// The summary's file names in OUTDIR: `summary.json` and `.csv`, or per shard of N > 1
/// `summary.shard-K-of-N.json` and `.csv`.
pub fn summary_names(shard: Shard) -> [String; 2] {
    let stem = if shard.count > 1 {
        format!("summary.shard-{}-of-{}", shard.index, shard.count)
    } else {
        "summary".to_string()
    };
    [format!("{stem}.json"), format!("{stem}.csv")]
}

/// The summary table for stdout.
pub fn table(records: &[Record]) -> String {
    let head = [
        "scene",
        "resolution",
        "samples",
        "seconds",
        "Mrays/s",
        "output",
        "status",
    ];
    let rows: Vec<[String; 7]> = records
        .iter()
        .map(|r| {
            [
                r.scene.clone(),
                r.resolution(),
                r.samples.map_or("-".into(), |s| s.to_string()),
                if r.status == Status::NotStarted {
                    "-".into()
                } else {
                    format!("{:.3}", r.seconds)
                },
                r.mrays_per_s.map_or("-".into(), |m| format!("{m:.2}")),
                r.output.clone(),
                r.status.name().to_string(),
            ]
        })
        .collect();
    let mut width = head.map(|h| h.chars().count());
    for row in &rows {
        for (i, c) in row.iter().enumerate() {
            width[i] = width[i].max(c.chars().count());
        }
    }
    let numeric = [false, false, true, true, true, false, false];
    let fmt_row = |cells: &[String]| -> String {
        let mut line = String::new();
        for (i, c) in cells.iter().enumerate() {
            let pad = width[i] - c.chars().count();
            if i > 0 {
                line.push_str("  ");
            }
            if numeric[i] {
                line.push_str(&" ".repeat(pad));
                line.push_str(c);
            } else {
                line.push_str(c);
                if i + 1 < cells.len() {
                    line.push_str(&" ".repeat(pad));
                }
            }
        }
        line.push('\n');
        line
    };
    let mut out = fmt_row(&head.map(String::from));
    out += &fmt_row(&width.map(|w| "-".repeat(w)));
    for row in &rows {
        out += &fmt_row(row);
    }
    out
}

/// summary.json: the batch's options, counts by status and one object per item. `batch_items` is
/// the number of items of the whole batch (all shards), so that joining the shards' summaries can
/// tell a complete set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    #[serde(default)]
    pub phongrt_version: Option<String>,
    pub shard: Shard,
    #[serde(default)]
    pub batch_items: Option<u64>,
    /// Which batch this is: a hash of the whole batch's sorted item list and its settings
    /// ([`crate::cmd::batch::batch_id`]), the same in every shard of one batch. `phongrt summary`
    /// refuses to join summaries whose ids differ.
    #[serde(default)]
    pub batch_id: Option<String>,
    /// The `--tiles` grid, `RxC`.
    #[serde(default)]
    pub tiles: Option<String>,
    #[serde(default)]
    pub interrupted: bool,
    #[serde(default)]
    pub counts: Counts,
    pub items: Vec<Record>,
}

impl Summary {
    pub fn new(
        items: Vec<Record>,
        shard: Shard,
        tiles: Option<TileGrid>,
        interrupted: bool,
        batch_items: usize,
    ) -> Summary {
        Summary {
            phongrt_version: Some(env!("CARGO_PKG_VERSION").to_string()),
            shard,
            batch_items: Some(batch_items as u64),
            batch_id: None,
            tiles: tiles.map(|g| g.to_string()),
            interrupted,
            counts: Counts::of(items.iter().map(|r| r.status)),
            items,
        }
    }

    /// summary.json's text (see `Layout`).
    pub fn json(&self) -> io::Result<Vec<u8>> {
        let mut out = Vec::new();
        self.serialize(&mut serde_json::Serializer::with_formatter(
            &mut out,
            Layout::default(),
        ))?;
        out.push(b'\n');
        Ok(out)
    }

    /// summary.csv's text: a header line, then one line per item (RFC 4180 quoting).
    pub fn csv(&self) -> io::Result<Vec<u8>> {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        w.write_record(CSV_HEADER.split(','))?;
        for r in &self.items {
            w.serialize(CsvRow::of(r))?;
        }
        w.into_inner().map_err(|e| e.into_error())
    }
}

/// summary.csv's header line: the fields of [`CsvRow`].
const CSV_HEADER: &str = "scene,output,status,width,height,samples,tile_x,tile_y,tile_width,tile_height,seconds,rays,mrays_per_s,hash,error,nonfinite_pixels";

/// One line of summary.csv: a [`Record`] flat, an absent value as an empty field, numbers with a
/// fraction with six decimals.
#[derive(Serialize)]
struct CsvRow<'a> {
    scene: &'a str,
    output: &'a str,
    status: Status,
    width: Option<u32>,
    height: Option<u32>,
    samples: Option<u32>,
    tile_x: Option<u32>,
    tile_y: Option<u32>,
    tile_width: Option<u32>,
    tile_height: Option<u32>,
    #[serde(serialize_with = "six_decimals")]
    seconds: f64,
    rays: u64,
    #[serde(serialize_with = "six_decimals_or_empty")]
    mrays_per_s: Option<f64>,
    hash: Option<&'a str>,
    error: Option<&'a str>,
    nonfinite_pixels: u64,
}

impl CsvRow<'_> {
    fn of(r: &Record) -> CsvRow<'_> {
        CsvRow {
            scene: &r.scene,
            output: &r.output,
            status: r.status,
            width: r.width,
            height: r.height,
            samples: r.samples,
            tile_x: r.tile.map(|t| t.x),
            tile_y: r.tile.map(|t| t.y),
            tile_width: r.tile.map(|t| t.width),
            tile_height: r.tile.map(|t| t.height),
            seconds: r.seconds,
            rays: r.rays,
            mrays_per_s: r.mrays_per_s,
            hash: r.hash.as_deref(),
            error: r.error.as_deref(),
            nonfinite_pixels: r.nonfinite_pixels,
        }
    }
}

fn six_decimals<S: serde::Serializer>(x: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.6}"))
}

fn six_decimals_or_empty<S: serde::Serializer>(
    x: &Option<f64>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    match x {
        Some(x) => six_decimals(x, s),
        None => s.serialize_none(),
    }
}

/// summary.json's layout for serde_json: the top object's members and the `items` list's entries one
/// a line (indented by two spaces a level), everything inside them on that line with `, ` and `: `
/// between members; numbers with a fraction with six decimals; besides serde_json's escapes,
/// backspace and form feed as `\u0008` / `\u000c` and U+2028, U+2029 escaped (they end a line in
/// JavaScript).
#[derive(Default)]
struct Layout {
    /// Open objects and lists: whether each is broken into lines, and whether it has an entry yet.
    open: Vec<(bool, bool)>,
}

impl Layout {
    fn open(&mut self, lines: bool, w: &mut (impl io::Write + ?Sized), c: &[u8]) -> io::Result<()> {
        self.open.push((lines, false));
        w.write_all(c)
    }

    fn close(&mut self, w: &mut (impl io::Write + ?Sized), c: &[u8]) -> io::Result<()> {
        let (lines, any) = self.open.pop().unwrap_or((false, false));
        if lines && any {
            w.write_all(b"\n")?;
            w.write_all(&b"  ".repeat(self.open.len()))?;
        }
        w.write_all(c)
    }

    fn entry(&mut self, w: &mut (impl io::Write + ?Sized), first: bool) -> io::Result<()> {
        let depth = self.open.len();
        let Some((lines, any)) = self.open.last_mut() else {
            return Ok(());
        };
        *any = true;
        if *lines {
            w.write_all(if first { b"\n" } else { b",\n" })?;
            w.write_all(&b"  ".repeat(depth))
        } else if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
}

impl serde_json::ser::Formatter for Layout {
    fn begin_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        let lines = self.open.is_empty();
        self.open(lines, w, b"{")
    }

    fn end_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.close(w, b"}")
    }

    fn begin_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        let lines = self.open.len() == 1;
        self.open(lines, w, b"[")
    }

    fn end_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.close(w, b"]")
    }

    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        self.entry(w, first)
    }

    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        self.entry(w, first)
    }

    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        w.write_all(b": ")
    }

    fn write_f64<W: ?Sized + io::Write>(&mut self, w: &mut W, x: f64) -> io::Result<()> {
        write!(w, "{x:.6}")
    }

    fn write_char_escape<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        escape: serde_json::ser::CharEscape,
    ) -> io::Result<()> {
        use serde_json::ser::{CharEscape, CompactFormatter};
        match escape {
            CharEscape::Backspace => w.write_all(b"\\u0008"),
            CharEscape::FormFeed => w.write_all(b"\\u000c"),
            other => CompactFormatter.write_char_escape(w, other),
        }
    }

    fn write_string_fragment<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        fragment: &str,
    ) -> io::Result<()> {
        let mut rest = fragment;
        while let Some(at) = rest.find(['\u{2028}', '\u{2029}']) {
            let c = rest[at..].chars().next().unwrap_or('\u{2028}');
            w.write_all(&rest.as_bytes()[..at])?;
            write!(w, "\\u{:04x}", c as u32)?;
            rest = &rest[at + c.len_utf8()..];
        }
        w.write_all(rest.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(scene: &str, error: Option<&str>, tile: Option<Tile>) -> Record {
        Record {
            samples: Some(4),
            width: Some(32),
            height: Some(16),
            tile,
            seconds: 1.5,
            rays: 2048,
            mrays_per_s: Some(0.25),
            hash: Some("00ff00ff00ff00ff".into()),
            error: error.map(String::from),
            ..Record::blank(Path::new(scene), Path::new("a.exr"), Status::Rendered)
        }
    }

    /// The layout and escapes, written out by hand: one item a line, six decimals, `\u0008`,
    /// `\u000c`, `\u2028` escaped, other controls as serde_json escapes them.
    #[test]
    fn summary_json_layout_and_escapes() {
        let tile = Tile {
            x: 16,
            y: 0,
            width: 16,
            height: 16,
        };
        let items = vec![
            record("q\"b\\s\n\t\u{8}\u{c}\u{1}\u{2028}.toml", None, Some(tile)),
            Record::blank(Path::new("n.toml"), Path::new("n.exr"), Status::NotStarted),
        ];
        let shard = Shard { index: 1, count: 2 };
        let s = Summary::new(items, shard, Some(TileGrid { rows: 1, cols: 2 }), true, 4);
        let json = String::from_utf8(s.json().unwrap()).unwrap();
        let want = concat!(
            "{\n",
            "  \"phongrt_version\": \"",
            env!("CARGO_PKG_VERSION"),
            "\",\n",
            "  \"shard\": {\"index\": 1, \"count\": 2},\n",
            "  \"batch_items\": 4,\n",
            "  \"batch_id\": null,\n",
            "  \"tiles\": \"1x2\",\n",
            "  \"interrupted\": true,\n",
            "  \"counts\": {\"rendered\": 1, \"skipped\": 0, \"failed\": 0, \"interrupted\": 0, \"not-started\": 1},\n",
            "  \"items\": [\n",
            "    {\"scene\": \"q\\\"b\\\\s\\n\\t\\u0008\\u000c\\u0001\\u2028.toml\", \"output\": \"a.exr\", \"status\": \"rendered\", \"width\": 32, \"height\": 16, \"samples\": 4, \"tile\": {\"x\": 16, \"y\": 0, \"width\": 16, \"height\": 16}, \"seconds\": 1.500000, \"rays\": 2048, \"mrays_per_s\": 0.250000, \"nonfinite_pixels\": 0, \"hash\": \"00ff00ff00ff00ff\", \"error\": null},\n",
            "    {\"scene\": \"n.toml\", \"output\": \"n.exr\", \"status\": \"not-started\", \"width\": null, \"height\": null, \"samples\": null, \"tile\": null, \"seconds\": 0.000000, \"rays\": 0, \"mrays_per_s\": null, \"nonfinite_pixels\": 0, \"hash\": null, \"error\": null}\n",
            "  ]\n",
            "}\n",
        );
        assert_eq!(json, want);
        // It reads back as the same summary (six decimals lose nothing here).
        let back: Summary = serde_json::from_str(&json).unwrap();
        assert_eq!(back, s);
        // No items: an empty list on the `items` line.
        let empty = Summary::new(Vec::new(), shard, None, false, 4);
        let json = String::from_utf8(empty.json().unwrap()).unwrap();
        assert!(json.ends_with("\"tiles\": null,\n  \"interrupted\": false,\n  \"counts\": {\"rendered\": 0, \"skipped\": 0, \"failed\": 0, \"interrupted\": 0, \"not-started\": 0},\n  \"items\": []\n}\n"), "{json}");
    }

    /// RFC 4180: a field with a comma, a quote or a line break is quoted, quotes doubled; an absent
    /// value is an empty field; the header is there without items too.
    #[test]
    fn summary_csv_quoting_and_columns() {
        let items = vec![
            record("plain.toml", Some("say \"hi\", then\nstop"), None),
            record("a,b.toml", None, None),
        ];
        let s = Summary::new(items, Shard::default(), None, false, 2);
        let csv = String::from_utf8(s.csv().unwrap()).unwrap();
        let header = CSV_HEADER;
        assert_eq!(
            csv,
            format!(
                "{header}\n\
                 plain.toml,a.exr,rendered,32,16,4,,,,,1.500000,2048,0.250000,00ff00ff00ff00ff,\"say \"\"hi\"\", then\nstop\",0\n\
                 \"a,b.toml\",a.exr,rendered,32,16,4,,,,,1.500000,2048,0.250000,00ff00ff00ff00ff,,0\n"
            )
        );
        let empty = Summary::new(Vec::new(), Shard::default(), None, false, 0);
        assert_eq!(empty.csv().unwrap(), format!("{header}\n").into_bytes());
        // The columns are CsvRow's fields, in order.
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(CsvRow::of(&s.items[1])).unwrap();
        let named = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(named.lines().next(), Some(header));
    }
}
