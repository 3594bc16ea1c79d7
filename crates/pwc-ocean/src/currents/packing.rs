//! CF packing and masking of one variable (CF conventions section 8.1, NUG "Attribute
//! Conventions"), done by the attribute types:
//!
//! - `_Unsigned` reinterprets the stored integers first;
//! - `scale_factor` and `add_offset` (either may be absent: 1 and 0) unpack in f64:
//!   value = raw * scale_factor + add_offset;
//! - `_FillValue` and `missing_value` are compared with the stored (packed) values when they
//!   have the variable's type or convert to it exactly; a value of the unpacked type (the type
//!   of `scale_factor`/`add_offset`) on a packed variable is compared with the unpacked value;
//!   any other value cannot be stored in the variable and is ignored (netCDF-C does the same:
//!   "_FillValue not used since it cannot be safely cast"). Nordic-4km's float32 1e37 on int16
//!   velocities is such a value;
//! - `valid_min`, `valid_max`, `valid_range` (which wins) apply to the stored values when they
//!   have the stored type, and to the unpacked values when the variable is packed and they have
//!   a floating-point type different from the stored one: Nordic-4km's int16 `Cs_r` carries a
//!   float64 range [-1, 0] in unpacked units; applied to the packed integers it would mask every
//!   level (netCDF4-python does that).
//!
//! netcdf-reader's own `read_variable_unpacked_masked` compares every mask attribute with the
//! stored values, whatever its type; this module is used instead.

use netcdf_reader::types::{NcAttrValue, NcType, NcVariable};
use netcdf_reader::unpack::SignParams;

/// How to turn the stored values of one variable into physical values (NaN where missing).
#[derive(Debug, Clone)]
pub(super) struct Packing {
    sign: Option<SignParams>,
    scale: f64,
    offset: f64,
    /// Missing values compared with the stored values (after `_Unsigned`).
    raw_missing: Vec<f64>,
    /// Missing values compared with the unpacked values.
    unpacked_missing: Vec<f64>,
    /// Valid range of the stored values.
    raw_range: (f64, f64),
    /// Valid range of the unpacked values.
    unpacked_range: (f64, f64),
}

/// The NetCDF type of an attribute's values (None for strings and user-defined types).
fn attr_type(v: &NcAttrValue) -> Option<NcType> {
    Some(match v {
        NcAttrValue::Bytes(_) => NcType::Byte,
        NcAttrValue::Shorts(_) => NcType::Short,
        NcAttrValue::Ints(_) => NcType::Int,
        NcAttrValue::Floats(_) => NcType::Float,
        NcAttrValue::Doubles(_) => NcType::Double,
        NcAttrValue::UBytes(_) => NcType::UByte,
        NcAttrValue::UShorts(_) => NcType::UShort,
        NcAttrValue::UInts(_) => NcType::UInt,
        NcAttrValue::Int64s(_) => NcType::Int64,
        NcAttrValue::UInt64s(_) => NcType::UInt64,
        _ => return None,
    })
}

fn is_float(t: &NcType) -> bool {
    matches!(t, NcType::Float | NcType::Double)
}

/// The value `x` as the variable's type `t` would store it, if it can be stored exactly.
fn as_stored(x: f64, t: &NcType) -> Option<f64> {
    let (lo, hi) = match t {
        NcType::Float => {
            let y = x as f32;
            return (f64::from(y) == x || x.is_nan()).then_some(f64::from(y));
        }
        NcType::Double => return Some(x),
        NcType::Byte => (-128.0, 127.0),
        NcType::UByte => (0.0, 255.0),
        NcType::Short => (-32768.0, 32767.0),
        NcType::UShort => (0.0, 65535.0),
        NcType::Int => (-2147483648.0, 2147483647.0),
        NcType::UInt => (0.0, 4294967295.0),
        NcType::Int64 => (-9.2e18, 9.2e18),
        NcType::UInt64 => (0.0, 1.8e19),
        _ => return None,
    };
    (x.fract() == 0.0 && x >= lo && x <= hi).then_some(x)
}

impl Packing {
    /// The packing of `var`, from its attributes.
    pub fn of(var: &NcVariable) -> Self {
        let sign = SignParams::from_variable(var);
        let num = |name: &str| var.attribute(name).and_then(|a| a.value.as_f64());
        let scale_attr = var
            .attribute("scale_factor")
            .or(var.attribute("add_offset"));
        let packed = scale_attr.is_some();
        let unpacked_type = scale_attr.and_then(|a| attr_type(&a.value));
        let stored = &var.dtype;
        // Where an attribute's values apply: true = unpacked values, false = stored values,
        // None = never (not storable in the variable).
        let applies_unpacked = |t: Option<NcType>, x: f64, range: bool| -> Option<bool> {
            let t = t?;
            if &t == stored || !packed {
                return if range || as_stored(x, stored).is_some() {
                    Some(false)
                } else {
                    None
                };
            }
            if unpacked_type.as_ref() == Some(&t) || (range && is_float(&t) && !is_float(stored)) {
                return Some(true);
            }
            as_stored(x, stored).map(|_| false)
        };
        let mut p = Packing {
            sign,
            scale: num("scale_factor").unwrap_or(1.0),
            offset: num("add_offset").unwrap_or(0.0),
            raw_missing: vec![],
            unpacked_missing: vec![],
            raw_range: (f64::NEG_INFINITY, f64::INFINITY),
            unpacked_range: (f64::NEG_INFINITY, f64::INFINITY),
        };
        for name in ["_FillValue", "missing_value"] {
            let Some(a) = var.attribute(name) else {
                continue;
            };
            let t = attr_type(&a.value);
            for x in a.value.as_f64_vec().unwrap_or_default() {
                match applies_unpacked(t.clone(), x, false) {
                    Some(true) => p.unpacked_missing.push(x),
                    Some(false) => {
                        let x = as_stored(x, stored).unwrap_or(x);
                        p.raw_missing.push(sign.map_or(x, |s| s.reinterpret(x)));
                    }
                    None => {}
                }
            }
        }
        let bound = |name: &str, k: usize| {
            var.attribute(name).and_then(|a| {
                let v = a.value.as_f64_vec()?;
                Some((attr_type(&a.value), *v.get(k)?))
            })
        };
        let (lo, hi) = if var.attribute("valid_range").is_some() {
            (bound("valid_range", 0), bound("valid_range", 1))
        } else {
            (bound("valid_min", 0), bound("valid_max", 0))
        };
        for (b, is_lo) in [(lo, true), (hi, false)] {
            let Some((t, x)) = b else { continue };
            let range = match applies_unpacked(t, x, true) {
                Some(true) => &mut p.unpacked_range,
                Some(false) => &mut p.raw_range,
                None => continue,
            };
            if is_lo {
                range.0 = x;
            } else {
                range.1 = x;
            }
        }
        p
    }

    /// The physical value of one stored value `raw` (NaN where missing or out of range).
    #[inline]
    pub fn value(&self, raw: f64) -> f64 {
        let raw = self.sign.map_or(raw, |s| s.reinterpret(raw));
        if raw.is_nan()
            || self.raw_missing.contains(&raw)
            || raw < self.raw_range.0
            || raw > self.raw_range.1
        {
            return f64::NAN;
        }
        let v = raw * self.scale + self.offset;
        if self.unpacked_missing.contains(&v)
            || v < self.unpacked_range.0
            || v > self.unpacked_range.1
        {
            return f64::NAN;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use netcdf_reader::types::NcAttribute;

    fn var(dtype: NcType, attrs: Vec<(&str, NcAttrValue)>) -> NcVariable {
        NcVariable {
            name: "x".into(),
            dimensions: vec![],
            dtype,
            attributes: attrs
                .into_iter()
                .map(|(n, value)| NcAttribute {
                    name: n.into(),
                    value,
                })
                .collect(),
            data_offset: 0,
            _data_size: 0,
            is_record_var: false,
            record_size: 0,
        }
    }

    /// Nordic-4km's Cs_r: int16, float64 scale/offset, float64 valid range in unpacked units.
    #[test]
    fn valid_range_in_unpacked_units() {
        let p = Packing::of(&var(
            NcType::Short,
            vec![
                (
                    "scale_factor",
                    NcAttrValue::Doubles(vec![-1.4124309892581232e-05]),
                ),
                (
                    "add_offset",
                    NcAttrValue::Doubles(vec![-0.46322637617192575]),
                ),
                ("valid_min", NcAttrValue::Doubles(vec![-1.0])),
                ("valid_max", NcAttrValue::Doubles(vec![0.0])),
            ],
        ));
        let top = p.value(-32766.0);
        assert!((top - (-32766.0 * -1.4124309892581232e-05 - 0.46322637617192575)).abs() < 1e-15);
        assert!((top - -0.000429238).abs() < 1e-8, "{top}");
        // A raw value whose unpacked value is above 0 (0.0917) is masked.
        assert!(p.value(-40000.0).is_nan());
    }

    /// Nordic-4km's u: int16 with a float32 _FillValue 1e37 that no int16 can hold.
    #[test]
    fn unstorable_fill_value_is_ignored() {
        let p = Packing::of(&var(
            NcType::Short,
            vec![
                ("scale_factor", NcAttrValue::Floats(vec![-2.3787688e-05])),
                ("add_offset", NcAttrValue::Floats(vec![0.3410598])),
                ("_FillValue", NcAttrValue::Floats(vec![1e37])),
            ],
        ));
        assert!((p.value(0.0) - f64::from(0.3410598f32)).abs() < 1e-15);
        assert!((p.value(8706.0) - 0.133964).abs() < 1e-6);
    }

    #[test]
    fn packed_fill_and_ranges() {
        // Fill in the stored type, range in the stored type.
        let p = Packing::of(&var(
            NcType::Short,
            vec![
                ("scale_factor", NcAttrValue::Floats(vec![0.5])),
                ("_FillValue", NcAttrValue::Shorts(vec![-32767])),
                ("valid_range", NcAttrValue::Shorts(vec![-100, 100])),
            ],
        ));
        assert!(p.value(-32767.0).is_nan());
        assert!(p.value(101.0).is_nan());
        assert_eq!(p.value(100.0), 50.0);
        // missing_value in the unpacked type.
        let q = Packing::of(&var(
            NcType::Short,
            vec![
                ("scale_factor", NcAttrValue::Doubles(vec![0.5])),
                ("missing_value", NcAttrValue::Doubles(vec![-1.0])),
            ],
        ));
        assert!(q.value(-2.0).is_nan());
        assert_eq!(q.value(-4.0), -2.0);
        // Unpacked float data with a double missing value storable as float.
        let r = Packing::of(&var(
            NcType::Float,
            vec![("missing_value", NcAttrValue::Doubles(vec![-999.0]))],
        ));
        assert!(r.value(-999.0).is_nan());
        assert_eq!(r.value(1.5), 1.5);
    }
}
