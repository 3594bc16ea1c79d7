//! Durations as users write them in problem files and on the command line: a number of seconds
//! (`3600`, `1.5e3`) or a number with a unit (`"90s"`, `"30min"`, `"72h"`, `"1.5 d"`). One parser
//! for every crate (the problem file's `horizon`, the float's time keys), so that the same text
//! means the same time everywhere.

use crate::error::{Error, Result};

/// Seconds per unit for the suffixes accepted after the number (case-insensitive).
fn unit_s(unit: &str) -> Option<f64> {
    Some(match unit {
        "" | "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
        "m" | "min" | "mins" | "minute" | "minutes" => 60.0,
        "h" | "hr" | "hrs" | "hour" | "hours" => 3600.0,
        "d" | "day" | "days" => 86_400.0,
        _ => return None,
    })
}

/// Parses a positive, finite duration (s); errors name `field` and show the accepted forms.
pub fn parse_duration_s(text: &str, field: &str) -> Result<f64> {
    let t = text.trim().to_ascii_lowercase();
    // A plain number first, so that exponents ("1.5e3") are not read as a unit.
    let (num, unit) = match t.parse::<f64>() {
        Ok(_) => (t.as_str(), ""),
        Err(_) => {
            // The unit is the trailing run of letters ("4e0s": 4e0 and s).
            let split = (t.char_indices().rev())
                .find(|(_, c)| !c.is_ascii_alphabetic())
                .map_or(0, |(i, c)| i + c.len_utf8());
            (t[..split].trim(), t[split..].trim())
        }
    };
    let scale = unit_s(unit).ok_or_else(|| {
        Error::input(
            field,
            format!("'{text}': unknown time unit '{unit}' (use s, min, h or d, e.g. \"72h\")"),
        )
    })?;
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && (v * scale).is_finite() => Ok(v * scale),
        _ => Err(Error::input(
            field,
            format!(
                "'{text}' is not a positive duration (a number of seconds, or e.g. \"72h\", \"30min\", \"90s\", \"2d\")"
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::parse_duration_s;

    #[test]
    fn units_and_plain_seconds() {
        let p = |s| parse_duration_s(s, "horizon").unwrap();
        assert_eq!(p("72h"), 259_200.0);
        assert_eq!(p("30min"), 1800.0);
        assert_eq!(p("90 s"), 90.0);
        assert_eq!(p("1.5 d"), 129_600.0);
        assert_eq!(p("2 Hours"), 7200.0);
        assert_eq!(p("17.39"), 17.39);
        assert_eq!(p("1.5e3"), 1500.0);
        // An exponent before the unit.
        assert_eq!(p("4e0s"), 4.0);
        assert_eq!(p("1e1 h"), 36_000.0);
        assert_eq!(p("2.5E-1min"), 15.0);
    }

    #[test]
    fn bad_text_names_the_field() {
        for bad in [
            "3 weeks", "-3h", "0", "h", "", "nan", "inf", "1e308d", "3 µs", "é",
        ] {
            let e = parse_duration_s(bad, "problem.horizon")
                .unwrap_err()
                .to_string();
            assert!(e.contains("problem.horizon"), "{bad}: {e}");
        }
    }
}
