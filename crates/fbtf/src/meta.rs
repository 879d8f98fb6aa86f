//! The JSON metadata document (spec §6.1, §7).

use std::cell::RefCell;
use std::collections::BTreeMap;

use serde::de::{DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::check::Checker;
use crate::error::{Error, FormatKind, Location, Result, UnsupportedKind};

/// The metadata schema version this crate implements (spec §10.3).
pub const SCHEMA_VERSION: u64 = 1;

/// Unknown keys, kept as they were (spec §7.1).
pub type Extra = BTreeMap<String, Value>;

/// The metadata of a Flat-BTF (spec §7.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    /// Schema version, [`SCHEMA_VERSION`].
    pub fbtf_meta: u64,
    /// The material.
    pub material: Material,
    /// Where the data came from.
    pub provenance: Provenance,
    /// Reference-space (classic BTF image) resolution.
    pub reference: Resolution,
    /// Flat-space resolution at level 0.
    pub flat: Resolution,
    /// View directions; their order is the view index.
    pub views: DirectionSet,
    /// Light directions; their order is the light index.
    pub lights: DirectionSet,
    /// Sample encoding and channels.
    pub samples: Samples,
    /// Mesostructure scale and units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesostructure: Option<Mesostructure>,
    /// Array descriptors. Written by [`crate::Writer`]; ignored when given to it. Required in a
    /// file (spec §7.2); [`Metadata::parse`] checks each descriptor on its own (FB4001, §8.1).
    #[serde(default)]
    pub arrays: Vec<ArrayDescriptor>,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

/// `material` (spec §7.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Name of the material.
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

/// `provenance` (spec §7.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Provenance {
    /// The tool that wrote the file.
    pub tool: String,
    /// Its version.
    pub tool_version: String,
    /// The command line that produced the file.
    pub command: String,
    /// Source files or data sets (required in a file, possibly empty: spec §7.2).
    pub sources: Vec<String>,
    /// Creation time, RFC 3339.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub created: Option<String>,
    /// The frame the classic source data was in (spec §2.7), informative: the file itself is in
    /// the spec's frame whatever this says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_frame: Option<String>,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

impl Provenance {
    /// Provenance naming this crate as the tool.
    pub fn this_tool(command: impl Into<String>, sources: Vec<String>) -> Self {
        Provenance {
            tool: "fbtf".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            command: command.into(),
            sources,
            created: None,
            source_frame: None,
            extra: Extra::new(),
        }
    }
}

/// A grid size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Resolution {
    /// Texels along x.
    pub width: u64,
    /// Texels along y.
    pub height: u64,
}

/// A direction in degrees (spec §2.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "(f64, f64)", into = "(f64, f64)")]
pub struct Direction {
    /// Polar angle from +z, degrees, [0, 90].
    pub theta: f64,
    /// Azimuth from +x towards +y, degrees, [0, 360).
    pub phi: f64,
}

impl From<(f64, f64)> for Direction {
    fn from((theta, phi): (f64, f64)) -> Self {
        Direction { theta, phi }
    }
}
impl From<Direction> for (f64, f64) {
    fn from(d: Direction) -> Self {
        (d.theta, d.phi)
    }
}

impl Direction {
    /// A direction from degrees.
    pub fn new(theta: f64, phi: f64) -> Self {
        Direction { theta, phi }
    }

    /// Unit vector `(sinθ cosφ, sinθ sinφ, cosθ)` (spec §2.4).
    pub fn to_vector(self) -> [f64; 3] {
        let (t, p) = (self.theta.to_radians(), self.phi.to_radians());
        [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
    }
}

/// A direction set (spec §7.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DirectionSet {
    /// Preset name, shorthand for its list.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The explicit list (filled from the preset when absent in a file).
    #[serde(default)]
    pub directions: Vec<Direction>,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

impl DirectionSet {
    /// A set from an explicit list; names the preset it equals, if any.
    pub fn from_list(directions: Vec<Direction>) -> Self {
        let preset = PRESETS
            .iter()
            .find(|p| same_list(&preset_directions(p).unwrap_or_default(), &directions))
            .map(|p| p.to_string());
        DirectionSet {
            preset,
            directions,
            extra: Extra::new(),
        }
    }

    /// The set of a named preset.
    pub fn preset(name: &str) -> Option<Self> {
        Some(DirectionSet {
            preset: Some(name.to_string()),
            directions: preset_directions(name)?,
            extra: Extra::new(),
        })
    }

    /// Number of directions.
    pub fn len(&self) -> usize {
        self.directions.len()
    }

    /// Whether the list is empty.
    pub fn is_empty(&self) -> bool {
        self.directions.is_empty()
    }
}

/// The presets of spec §7.3.
pub const PRESETS: [&str; 2] = ["ubo2003-81", "ubo2014-151"];

/// The directions of a preset (spec §7.3).
pub fn preset_directions(name: &str) -> Option<Vec<Direction>> {
    let rings: Vec<(f64, usize, f64)> = match name {
        "ubo2003-81" => [0.0, 15.0, 30.0, 45.0, 60.0, 75.0]
            .into_iter()
            .zip([1, 6, 12, 18, 20, 24])
            .map(|(t, n)| (t, n, 0.0))
            .collect(),
        "ubo2014-151" => {
            let thetas = [0.0, 11.0, 23.5, 30.0, 37.5, 45.0, 52.5, 60.0, 67.5, 75.0];
            let counts = [1, 6, 12, 12, 12, 18, 18, 24, 24, 24];
            let offsets = [0.0, 15.0, 0.0, 15.0, 0.0, 0.0, 7.5, 0.0, 7.5, 0.0];
            (0..10)
                .map(|k| (thetas[k], counts[k], offsets[k]))
                .collect()
        }
        _ => return None,
    };
    let mut out = Vec::new();
    for (theta, n, offset) in rings {
        for k in 0..n {
            let phi = if theta == 0.0 {
                0.0
            } else {
                offset + 360.0 * k as f64 / n as f64
            };
            out.push(Direction { theta, phi });
        }
    }
    Some(out)
}

fn same_list(a: &[Direction], b: &[Direction]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x.theta - y.theta).abs() <= 1e-9 && (x.phi - y.phi).abs() <= 1e-9)
}

/// Sample encoding (spec §7.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleEncoding {
    /// 8-bit, sRGB transfer function.
    U8Srgb,
    /// Half floats, linear.
    F16Linear,
    /// Floats, linear.
    F32Linear,
}

impl SampleEncoding {
    /// The name used in the file.
    pub fn name(self) -> &'static str {
        match self {
            SampleEncoding::U8Srgb => "u8_srgb",
            SampleEncoding::F16Linear => "f16_linear",
            SampleEncoding::F32Linear => "f32_linear",
        }
    }

    /// Linear values as samples of this encoding, little-endian, in the same order (§7.4): the
    /// exact 8-bit sRGB code ([`crate::colour::linear_f32_to_srgb8`]), or the value rounded to
    /// `f16` or kept as `f32`.
    pub fn encode_linear(self, linear: &[f32]) -> Vec<u8> {
        match self {
            SampleEncoding::U8Srgb => {
                let mut out = Vec::with_capacity(linear.len());
                crate::colour::linear_f32_slice_to_srgb8(linear, &mut out);
                out
            }
            SampleEncoding::F16Linear => linear
                .iter()
                .flat_map(|&x| half::f16::from_f32(x).to_le_bytes())
                .collect(),
            SampleEncoding::F32Linear => linear.iter().flat_map(|&x| x.to_le_bytes()).collect(),
        }
    }
}

/// Colour space (spec §7.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ColorSpace {
    /// sRGB / Rec. 709 primaries, D65.
    Srgb,
    /// CIE XYZ.
    Xyz,
    /// Not known.
    Unspecified,
}

/// `samples` (spec §7.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Samples {
    /// Encoding of reflectance samples.
    pub encoding: SampleEncoding,
    /// Channel names in order.
    pub channels: Vec<String>,
    /// Colour space.
    pub color_space: ColorSpace,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

impl Samples {
    /// RGB samples in sRGB.
    pub fn rgb(encoding: SampleEncoding) -> Self {
        Samples {
            encoding,
            channels: vec!["R".into(), "G".into(), "B".into()],
            color_space: ColorSpace::Srgb,
            extra: Extra::new(),
        }
    }
}

/// `mesostructure` (spec §7.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mesostructure {
    /// Units of heights and positions: `tile_width`.
    pub units: String,
    /// Largest height, in tile widths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_height: Option<f64>,
    /// Physical width of one tile in millimetres, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tile_size_mm: Option<f64>,
    /// Height (tile widths) of the plane the classic images are registered to; absent = 0, the
    /// sample's base (spec §2.2, §9.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_plane: Option<f64>,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

/// One array descriptor as stored (spec §8.1). Element type and codecs are kept as written so that
/// arrays a reader does not understand can be reported and copied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArrayDescriptor {
    /// Layer name.
    pub name: String,
    /// Resolution level.
    pub level: u64,
    /// Whether a reader that does not know the name must refuse the file.
    pub critical: bool,
    /// Element type name.
    pub dtype: String,
    /// Shape.
    pub shape: Vec<u64>,
    /// Chunk shape.
    pub chunk_shape: Vec<u64>,
    /// Codec pipeline.
    pub codecs: Vec<CodecDescriptor>,
    /// Ordinal of the array's TIDX section.
    pub tile_index: u64,
    /// Layer-specific attributes.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub attrs: Extra,
    /// Unknown keys, kept.
    #[serde(flatten)]
    pub extra: Extra,
}

/// One codec of a pipeline as stored (spec §8.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CodecDescriptor {
    /// Codec id.
    pub id: String,
    /// Parameters.
    #[serde(flatten)]
    pub params: Extra,
}

impl Metadata {
    /// A metadata document with the required fields and empty arrays.
    pub fn new(
        name: impl Into<String>,
        reference: Resolution,
        flat: Resolution,
        views: DirectionSet,
        lights: DirectionSet,
        samples: Samples,
        provenance: Provenance,
    ) -> Self {
        Metadata {
            fbtf_meta: SCHEMA_VERSION,
            material: Material {
                name: name.into(),
                description: None,
                extra: Extra::new(),
            },
            provenance,
            reference,
            flat,
            views,
            lights,
            samples,
            mesostructure: None,
            arrays: Vec::new(),
            extra: Extra::new(),
        }
    }

    /// Parse and check the `META` bytes (spec §6.1, §7). Returns the metadata and the unknown keys
    /// found (as JSON pointers) for FB3008 notices.
    pub fn parse(bytes: &[u8], offset: u64) -> Result<(Metadata, Vec<String>)> {
        let mut chk = Checker::strict();
        match Self::parse_checked(bytes, offset, &mut chk)? {
            Some(m) => Ok(m),
            None => Err(Error::usage("metadata could not be checked")),
        }
    }

    /// [`Metadata::parse`] reporting to a checker; `None` when the document cannot be used.
    /// The checks run in the order of spec §13.1, step 5.
    pub fn parse_checked(
        bytes: &[u8],
        offset: u64,
        chk: &mut Checker,
    ) -> Result<Option<(Metadata, Vec<String>)>> {
        let loc = || Location::section("META").at(offset);
        let field = |m: String| Error::format(FormatKind::MetadataField, loc(), m);
        let text = match std::str::from_utf8(bytes) {
            Ok(t) => t,
            Err(e) => {
                return chk.fatal(Error::format(
                    FormatKind::MetadataSyntax,
                    Location::section("META").at(offset + e.valid_up_to() as u64),
                    "metadata is not valid UTF-8",
                ));
            }
        };
        let (value, duplicate) = match parse_unique(text) {
            Ok(v) => v,
            Err(e) => {
                return chk.fatal(Error::format(
                    FormatKind::MetadataSyntax,
                    loc(),
                    format!("metadata is not JSON: {e}"),
                ));
            }
        };
        let Value::Object(mut obj) = value else {
            return chk.fatal(Error::format(
                FormatKind::MetadataSyntax,
                loc(),
                "metadata is JSON but not an object",
            ));
        };
        // Spec §6.1: repeated names are refused, whatever a JSON library would make of them.
        if let Some(name) = duplicate {
            return chk.fatal(Error::format(
                FormatKind::DuplicateKey,
                loc(),
                format!("{name} appears twice in one object, expected unique names"),
            ));
        }
        // Spec §7.1, §7.2: an integer is a token without fraction, exponent or sign, so `1.0`
        // is of the wrong type (FB3004), another integer an unknown schema (FB3003).
        match obj.get("fbtf_meta") {
            Some(Value::Number(n)) if n.as_u64() == Some(SCHEMA_VERSION) => {}
            Some(Value::Number(n)) if n.as_u64().is_some() => {
                return chk.fatal(Error::unsupported(
                    UnsupportedKind::MetadataSchema,
                    loc(),
                    format!("fbtf_meta is {n}, this reader implements schema 1"),
                ));
            }
            other => {
                return chk.fatal(field(format!(
                    "/fbtf_meta is {}, expected the integer 1",
                    other.map_or("missing".to_string(), |v| v.to_string())
                )));
            }
        }
        // `arrays` is required (spec §7.2); its descriptors are checked one by one (§8.1).
        let arrays = match obj.remove("arrays") {
            Some(Value::Array(a)) => a,
            other => {
                return chk.fatal(field(format!(
                    "/arrays is {}, expected an array of descriptors",
                    other.map_or("missing".to_string(), |v| v.to_string())
                )));
            }
        };
        if let Some(e) = wrong_shapes(&obj) {
            return chk.fatal(field(e));
        }
        let resolution_keys = resolution_unknown_keys(&obj);
        let mut meta: Metadata = match serde_json::from_value(Value::Object(obj)) {
            Ok(m) => m,
            Err(e) => return chk.fatal(field(format!("metadata: {e}"))),
        };
        let mut usable = meta.check_ranges(offset, chk)?;
        for (which, set) in [("views", &mut meta.views), ("lights", &mut meta.lights)] {
            if let Err(e) = resolve_set(which, set, offset) {
                chk.report(e)?;
            }
        }
        usable &= meta.check_direction_sets(offset, chk)?;
        if !usable {
            return Ok(None);
        }
        let mut array_keys = Vec::new();
        for (k, v) in arrays.into_iter().enumerate() {
            match parse_descriptor(k, v, offset) {
                Ok((d, keys)) => {
                    meta.arrays.push(d);
                    array_keys.extend(keys);
                }
                Err(e) => chk.report(e)?,
            }
        }
        let mut unknown = meta.unknown_keys(&resolution_keys);
        unknown.extend(array_keys);
        Ok(Some((meta, unknown)))
    }

    /// Check the rules of spec §7 that serde does not.
    pub fn check(&self, offset: u64) -> Result<()> {
        self.check_into(offset, &mut Checker::strict()).map(|_| ())
    }

    /// [`Metadata::check`] reporting to a checker. `Ok(false)` if the metadata is not usable for
    /// checking arrays (a resolution or a direction set is broken).
    pub fn check_into(&self, offset: u64, chk: &mut Checker) -> Result<bool> {
        let ranges = self.check_ranges(offset, chk)?;
        Ok(self.check_direction_sets(offset, chk)? && ranges)
    }

    /// Ranges of spec §7.2 and §7.4 (FB3004), in the order of §13.1 step 5. `Ok(false)` if a
    /// resolution or the channel list is broken.
    fn check_ranges(&self, offset: u64, chk: &mut Checker) -> Result<bool> {
        let loc = || Location::section("META").at(offset);
        let field = |m: String| Error::format(FormatKind::MetadataField, loc(), m);
        let mut usable = true;
        for (what, r) in [("reference", self.reference), ("flat", self.flat)] {
            if r.width == 0 || r.height == 0 {
                chk.report(field(format!(
                    "/{what} is {}x{}, expected sizes of at least 1",
                    r.width, r.height
                )))?;
                usable = false;
            }
        }
        let c = self.samples.channels.len();
        if !(1..=16).contains(&c) {
            chk.report(field(format!(
                "/samples/channels has {c} entries, expected 1 to 16"
            )))?;
            usable = false;
        }
        if self.material.name.is_empty() {
            chk.report(field("/material/name is empty".to_string()))?;
        }
        if let Some(m) = &self.mesostructure {
            // Spec §7.2: one unit only; ranges inclusive as written (`!(x >= 0)` is also NaN).
            if m.units != "tile_width" {
                chk.report(field(format!(
                    "/mesostructure/units is {:?}, expected \"tile_width\"",
                    m.units
                )))?;
            }
            for (key, v, positive) in [
                ("max_height", m.max_height, false),
                ("tile_size_mm", m.tile_size_mm, true),
                ("reference_plane", m.reference_plane, false),
            ] {
                if let Some(x) = v
                    && !(if positive { x > 0.0 } else { x >= 0.0 })
                {
                    chk.report(field(format!(
                        "/mesostructure/{key} is {x}, expected a number {}",
                        if positive { "> 0" } else { ">= 0" }
                    )))?;
                }
            }
        }
        Ok(usable)
    }

    /// Direction lists (spec §7.3: FB3004 empty, FB3005 range, FB3006 duplicates). `Ok(false)`
    /// if a list is empty or has an invalid direction.
    fn check_direction_sets(&self, offset: u64, chk: &mut Checker) -> Result<bool> {
        let mut usable = true;
        for (which, set) in [("views", &self.views), ("lights", &self.lights)] {
            for e in direction_findings(which, &set.directions, offset) {
                if e.kind() == crate::ErrorKind::Format(FormatKind::MetadataField) {
                    usable = false;
                }
                chk.report(e)?;
            }
        }
        Ok(usable)
    }

    /// Unknown keys as JSON pointers, in the order of spec §13.1 step 5; `resolution_keys` are
    /// those of `reference` and `flat` (which keep none), descriptors list theirs themselves
    /// ([`parse_descriptor`]).
    fn unknown_keys(&self, resolution_keys: &[String]) -> Vec<String> {
        let mut out = Vec::new();
        let parts = [
            ("", &self.extra),
            ("/material", &self.material.extra),
            ("/provenance", &self.provenance.extra),
        ];
        for (prefix, e) in parts {
            out.extend(e.keys().map(|k| format!("{prefix}/{k}")));
        }
        out.extend(resolution_keys.iter().cloned());
        let mut parts = vec![
            ("/views", &self.views.extra),
            ("/lights", &self.lights.extra),
            ("/samples", &self.samples.extra),
        ];
        if let Some(m) = &self.mesostructure {
            parts.push(("/mesostructure", &m.extra));
        }
        for (prefix, e) in parts {
            out.extend(e.keys().map(|k| format!("{prefix}/{k}")));
        }
        out
    }

    /// Serialize as the `META` bytes (deterministic: fixed key order, sorted unknown keys).
    pub fn to_json_bytes(&self) -> Result<Vec<u8>> {
        serde_json::to_vec(self)
            .map_err(|e| Error::usage(format!("the metadata does not serialize to JSON: {e}")))
    }
}

/// Parse JSON, recording the first name repeated within one object (spec §6.1): `None` when
/// every object has unique names. Syntax errors win over a repeated name (spec §13.1 step 5).
fn parse_unique(text: &str) -> std::result::Result<(Value, Option<String>), serde_json::Error> {
    let first = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(text);
    let v = Unique {
        path: String::new(),
        first: &first,
    }
    .deserialize(&mut de)?;
    de.end()?;
    Ok((v, first.into_inner()))
}

/// A JSON value whose objects are checked for repeated names; `path` is its JSON pointer.
struct Unique<'a> {
    path: String,
    first: &'a RefCell<Option<String>>,
}

impl<'de> DeserializeSeed<'de> for Unique<'_> {
    type Value = Value;
    fn deserialize<D: serde::Deserializer<'de>>(
        self,
        d: D,
    ) -> std::result::Result<Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Unique<'_> {
    type Value = Value;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> std::result::Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> std::result::Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> std::result::Result<Value, E> {
        // JSON text cannot hold NaN or infinity; serde_json refuses overflowing tokens itself.
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> std::result::Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> std::result::Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Value, A::Error> {
        let mut out = Vec::new();
        while let Some(v) = seq.next_element_seed(Unique {
            path: format!("{}/{}", self.path, out.len()),
            first: self.first,
        })? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(k) = map.next_key::<String>()? {
            let path = format!("{}/{k}", self.path);
            let v = map.next_value_seed(Unique {
                path: path.clone(),
                first: self.first,
            })?;
            if out.insert(k, v).is_some() {
                let mut first = self.first.borrow_mut();
                if first.is_none() {
                    *first = Some(path);
                }
            }
        }
        Ok(Value::Object(out))
    }
}

/// Values whose JSON type serde would accept in another spelling than spec §7.1 allows: an
/// array for the `reference`/`flat` objects, `null` for an optional key.
fn wrong_shapes(obj: &Map<String, Value>) -> Option<String> {
    for key in ["reference", "flat"] {
        if let Some(v) = obj.get(key)
            && !v.is_object()
        {
            return Some(format!(
                "/{key} is {v}, expected an object with width and height"
            ));
        }
    }
    let optional: [(&str, &[&str]); 5] = [
        ("material", &["description"]),
        ("provenance", &["created", "source_frame"]),
        ("views", &["preset"]),
        ("lights", &["preset"]),
        (
            "mesostructure",
            &["max_height", "tile_size_mm", "reference_plane"],
        ),
    ];
    if obj.get("mesostructure").is_some_and(Value::is_null) {
        return Some("/mesostructure is null, expected an object".into());
    }
    for (parent, keys) in optional {
        let Some(Value::Object(o)) = obj.get(parent) else {
            continue;
        };
        for k in keys {
            if o.get(*k).is_some_and(Value::is_null) {
                return Some(format!("/{parent}/{k} is null, expected a value or no key"));
            }
        }
    }
    None
}

/// Unknown keys of `reference` and `flat`, which have no place to keep them.
fn resolution_unknown_keys(obj: &Map<String, Value>) -> Vec<String> {
    let mut out = Vec::new();
    for key in ["reference", "flat"] {
        if let Some(Value::Object(o)) = obj.get(key) {
            let mut keys: Vec<&String> = o
                .keys()
                .filter(|k| *k != "width" && *k != "height")
                .collect();
            keys.sort();
            out.extend(keys.into_iter().map(|k| format!("/{key}/{k}")));
        }
    }
    out
}

/// One entry of `arrays` (spec §8.1): every key but `attrs` required, of its type (FB4001,
/// reported for this array). Returns the descriptor and its unknown keys and codec parameters
/// (spec §8.4), as JSON pointers.
fn parse_descriptor(k: usize, v: Value, offset: u64) -> Result<(ArrayDescriptor, Vec<String>)> {
    let label = match (
        v.get("name").and_then(Value::as_str),
        v.get("level").and_then(Value::as_u64),
    ) {
        (Some(n), Some(l)) => Some(format!("{n}@{l}")),
        _ => None,
    };
    let bad = |m: String| {
        let loc = match &label {
            Some(l) => Location::array(l.clone()),
            None => Location::section("META").at(offset),
        };
        Error::format(
            FormatKind::ArrayDescriptor,
            loc,
            format!("/arrays/{k}: {m}"),
        )
    };
    if !v.is_object() {
        return Err(bad(format!("{v} is not an object")));
    }
    let d: ArrayDescriptor = serde_json::from_value(v).map_err(|e| bad(e.to_string()))?;
    let mut keys: Vec<String> = d.extra.keys().map(|x| format!("/arrays/{k}/{x}")).collect();
    for (j, c) in d.codecs.iter().enumerate() {
        let known: &[&str] = match c.id.as_str() {
            "zstd" => &["level"],
            "shuffle" => &[],
            _ => continue, // an unknown codec: its parameters mean nothing to this reader
        };
        if c.id == "zstd"
            && let Some(l) = c.params.get("level")
            && !(l.is_i64() || l.is_u64())
        {
            return Err(bad(format!(
                "codec {j}: zstd level is {l}, expected an integer"
            )));
        }
        keys.extend(
            c.params
                .keys()
                .filter(|p| !known.contains(&p.as_str()))
                .map(|p| format!("/arrays/{k}/codecs/{j}/{p}")),
        );
    }
    Ok((d, keys))
}

fn resolve_set(which: &str, set: &mut DirectionSet, offset: u64) -> Result<()> {
    let loc = || Location::section("META").at(offset);
    if let Some(p) = &set.preset {
        match preset_directions(p) {
            Some(list) => {
                if set.directions.is_empty() {
                    set.directions = list;
                } else if !same_list(&list, &set.directions) {
                    return Err(Error::format(
                        FormatKind::Preset,
                        loc(),
                        format!(
                            "/{which}: preset {p} has {} directions that differ from the {} listed",
                            list.len(),
                            set.directions.len()
                        ),
                    ));
                }
            }
            None if set.directions.is_empty() => {
                return Err(Error::format(
                    FormatKind::Preset,
                    loc(),
                    format!("/{which}: unknown preset {p:?} and no explicit list"),
                ));
            }
            None => {}
        }
    }
    Ok(())
}

/// Check a direction list (spec §7.3: FB3004 empty, FB3005 range, FB3006 duplicates).
pub fn check_directions(which: &str, dirs: &[Direction], offset: u64) -> Result<()> {
    match direction_findings(which, dirs, offset).into_iter().next() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Every problem of a direction list (at most one duplicate pair per direction).
fn direction_findings(which: &str, dirs: &[Direction], offset: u64) -> Vec<Error> {
    let loc = || Location::section("META").at(offset);
    let mut out = Vec::new();
    if dirs.is_empty() {
        out.push(Error::format(
            FormatKind::MetadataField,
            loc(),
            format!("/{which}/directions is empty, expected at least one direction"),
        ));
    }
    for (k, d) in dirs.iter().enumerate() {
        // `contains` is false for NaN, so this also refuses non-finite angles.
        if !((0.0..=90.0).contains(&d.theta) && (0.0..360.0).contains(&d.phi)) {
            out.push(Error::format(
                FormatKind::Direction,
                loc(),
                format!(
                    "/{which}/directions/{k} is ({}, {}), expected θ in [0, 90] and φ in [0, 360)",
                    d.theta, d.phi
                ),
            ));
        }
    }
    if !out.is_empty() {
        return out;
    }
    // Duplicates: sort unit vectors by x and compare neighbours within 1e-6 (O(n log n) typically).
    let mut v: Vec<([f64; 3], usize)> = dirs
        .iter()
        .enumerate()
        .map(|(k, d)| (d.to_vector(), k))
        .collect();
    v.sort_by(|a, b| a.0[0].total_cmp(&b.0[0]));
    let mut reported = std::collections::HashSet::new();
    for a in 0..v.len() {
        for b in a + 1..v.len() {
            if v[b].0[0] - v[a].0[0] > 1e-6 {
                break;
            }
            let d2: f64 = (0..3).map(|c| (v[a].0[c] - v[b].0[c]).powi(2)).sum();
            let (i, j) = (v[a].1.min(v[b].1), v[a].1.max(v[b].1));
            if d2.sqrt() < 1e-6 && reported.insert(j) {
                out.push(Error::format(
                    FormatKind::DuplicateDirection,
                    loc(),
                    format!(
                        "/{which}/directions/{i} and /{which}/directions/{j} are the same direction"
                    ),
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_have_their_counts() {
        assert_eq!(preset_directions("ubo2003-81").unwrap().len(), 81);
        assert_eq!(preset_directions("ubo2014-151").unwrap().len(), 151);
        for p in PRESETS {
            check_directions(p, &preset_directions(p).unwrap(), 0).unwrap();
        }
    }

    #[test]
    fn from_list_recognises_preset() {
        let s = DirectionSet::from_list(preset_directions("ubo2003-81").unwrap());
        assert_eq!(s.preset.as_deref(), Some("ubo2003-81"));
        let s = DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]);
        assert_eq!(s.preset, None);
    }

    /// A complete, valid metadata document as JSON text, with `edit` applied to its text.
    fn doc(edit: impl Fn(&str) -> String) -> Vec<u8> {
        let text = r#"{"fbtf_meta":1,"material":{"name":"m"},"provenance":{"tool":"t","tool_version":"1","command":"c","sources":[]},"reference":{"width":2,"height":2},"flat":{"width":2,"height":2},"views":{"directions":[[0.0,0.0]]},"lights":{"directions":[[0.0,0.0]]},"samples":{"encoding":"u8_srgb","channels":["Y"],"color_space":"srgb"},"arrays":[{"name":"reflectance","level":0,"critical":true,"dtype":"u8","shape":[1,1,2,2,1],"chunk_shape":[1,1,2,2,1],"codecs":[{"id":"zstd","level":3}],"tile_index":1}]}"#;
        edit(text).into_bytes()
    }

    /// The codes of every finding of a collecting parse, and the unknown keys.
    fn codes(bytes: &[u8]) -> (Vec<&'static str>, Vec<String>) {
        let mut chk = Checker::collecting(100);
        let keys = match Metadata::parse_checked(bytes, 0, &mut chk).unwrap() {
            Some((_, keys)) => keys,
            None => Vec::new(),
        };
        (chk.findings.iter().map(|f| f.code).collect(), keys)
    }

    #[test]
    fn the_reference_document_is_valid() {
        assert_eq!(codes(&doc(|t| t.to_string())), (vec![], vec![]));
    }

    #[test]
    fn repeated_names_are_refused_at_any_depth_after_unescaping() {
        // Spec §6.1, FB3009.
        for (from, to) in [
            (r#""name":"m""#, r#""name":"m","name":"n""#),
            (
                r#""width":2,"height":2}"#,
                r#""width":2,"height":2,"width":2}"#,
            ),
            (r#""level":3"#, r#""level":3,"\u006cevel":3"#),
            (r#""fbtf_meta":1"#, r#""fbtf_meta":1,"fbtf_meta":1"#),
        ] {
            let (c, _) = codes(&doc(|t| t.replacen(from, to, 1)));
            assert_eq!(c, vec!["FB3009"], "{to}");
        }
        // Syntax errors come first (spec §13.1 step 5).
        let (c, _) = codes(&doc(|t| {
            t.replacen(r#""name":"m""#, r#""name":"m","name":"n""#, 1) + "x"
        }));
        assert_eq!(c, vec!["FB3001"]);
    }

    #[test]
    fn integers_are_decided_by_the_token() {
        // Spec §7.1: 1.0, -0, 4e0 are not integers; another integer schema is FB3003.
        let fbtf_meta = |v: &str| {
            codes(&doc(|t| {
                t.replacen(r#""fbtf_meta":1"#, &format!(r#""fbtf_meta":{v}"#), 1)
            }))
            .0
        };
        assert_eq!(fbtf_meta("1.0"), vec!["FB3004"]);
        assert_eq!(fbtf_meta("1e0"), vec!["FB3004"]);
        assert_eq!(fbtf_meta("-1"), vec!["FB3004"]);
        assert_eq!(fbtf_meta("2"), vec!["FB3003"]);
        assert_eq!(fbtf_meta("1e400"), vec!["FB3001"]);
        for width in ["2.0", "-0", "2e0", "18446744073709551616", "\"2\""] {
            let c = codes(&doc(|t| {
                t.replacen(r#""width":2"#, &format!(r#""width":{width}"#), 1)
            }))
            .0;
            assert_eq!(c, vec!["FB3004"], "width {width}");
        }
        // In a descriptor, the same is FB4001 (spec §8.1), and the document stays usable.
        let c = codes(&doc(|t| t.replacen("[1,1,2,2,1]", "[1,1,2.0,2,1]", 1))).0;
        assert_eq!(c, vec!["FB4001"]);
        // The zstd level may be negative, but must be an integer.
        assert_eq!(
            codes(&doc(|t| t.replacen(r#""level":3"#, r#""level":-5"#, 1))).0,
            vec![] as Vec<&str>
        );
        let c = codes(&doc(|t| t.replacen(r#""level":3"#, r#""level":3.5"#, 1))).0;
        assert_eq!(c, vec!["FB4001"]);
    }

    #[test]
    fn keys_and_ranges_of_7_2() {
        let one = |from: &str, to: &str| codes(&doc(|t| t.replacen(from, to, 1))).0;
        assert_eq!(
            one(r#""flat":{"width":2,"height":2}"#, r#""flat":[2,2]"#),
            vec!["FB3004"]
        );
        assert_eq!(one(r#","sources":[]"#, ""), vec!["FB3004"]);
        assert_eq!(one(r#""name":"m""#, r#""name":"""#), vec!["FB3004"]);
        assert_eq!(
            one(r#""name":"m""#, r#""name":"m","description":null"#),
            vec!["FB3004"]
        );
        assert_eq!(one(r#","arrays":[{"#, r#","ignored":[{"#), vec!["FB3004"]);
        let meso = |m: &str| one(r#""arrays":"#, &format!(r#""mesostructure":{m},"arrays":"#));
        assert_eq!(
            meso(r#"{"units":"tile_width","max_height":0}"#),
            vec![] as Vec<&str>
        );
        assert_eq!(meso(r#"{"units":"mm"}"#), vec!["FB3004"]);
        assert_eq!(meso(r#"{"max_height":0.1}"#), vec!["FB3004"]);
        assert_eq!(
            meso(r#"{"units":"tile_width","tile_size_mm":0}"#),
            vec!["FB3004"]
        );
        assert_eq!(
            meso(r#"{"units":"tile_width","reference_plane":-0.5}"#),
            vec!["FB3004"]
        );
        // A descriptor without a required key: FB4001, and only that array is dropped.
        assert_eq!(one(r#","tile_index":1"#, ""), vec!["FB4001"]);
        assert_eq!(
            one(r#""codecs":[{"id":"zstd","level":3}],"#, ""),
            vec!["FB4001"]
        );
        assert_eq!(
            one(r#"{"id":"zstd","level":3}"#, r#"{"level":3}"#),
            vec!["FB4001"]
        );
    }

    #[test]
    fn unknown_keys_and_codec_parameters_are_reported() {
        let (c, keys) = codes(&doc(|t| {
            t.replacen(r#""level":3}"#, r#""level":3,"window_log":20}"#, 1)
                .replacen(
                    r#""width":2,"height":2},"flat""#,
                    r#""width":2,"height":2,"depth":1},"flat""#,
                    1,
                )
                .replacen(r#""tile_index":1}"#, r#""tile_index":1,"note":"x"}"#, 1)
        }));
        assert_eq!(c, vec![] as Vec<&str>);
        assert_eq!(
            keys,
            vec![
                "/reference/depth",
                "/arrays/0/note",
                "/arrays/0/codecs/0/window_log"
            ]
        );
    }

    #[test]
    fn the_source_frame_is_a_known_informative_string() {
        let with = |v: &str| {
            let key = format!(r#""sources":[],"source_frame":{v}}}"#);
            doc(move |t| t.replacen(r#""sources":[]}"#, &key, 1))
        };
        // A name of spec §2.7 or one it does not list (a label): known, no finding.
        assert_eq!(codes(&with(r#""rows-flipped""#)), (vec![], vec![]));
        assert_eq!(codes(&with(r#""turned-90""#)), (vec![], vec![]));
        let (m, _) =
            Metadata::parse_checked(&with(r#""phi-clockwise""#), 0, &mut Checker::collecting(10))
                .unwrap()
                .unwrap();
        assert_eq!(m.provenance.source_frame.as_deref(), Some("phi-clockwise"));
        // Not a string, or null: the wrong type.
        assert_eq!(codes(&with("3")).0, vec!["FB3004"]);
        assert_eq!(codes(&with("null")).0, vec!["FB3004"]);
    }

    #[test]
    fn duplicate_direction_found() {
        let d = vec![
            Direction::new(30.0, 10.0),
            Direction::new(0.0, 0.0),
            Direction::new(30.0, 10.0),
        ];
        let e = check_directions("views", &d, 0).unwrap_err();
        assert_eq!(
            e.kind(),
            crate::ErrorKind::Format(FormatKind::DuplicateDirection)
        );
        // θ = 0 with different φ is the same direction.
        let d = vec![Direction::new(0.0, 0.0), Direction::new(0.0, 90.0)];
        assert!(check_directions("views", &d, 0).is_err());
    }
}
