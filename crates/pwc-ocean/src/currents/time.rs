//! Time: the proleptic Gregorian calendar, ISO-8601 UTC times, durations and CF time units
//! (`"<unit> since <date-time>"`, CF conventions section 4.4), all as UTC seconds since
//! 1970-01-01 00:00:00 (s).
//!
//! Why not `netcdf_reader::cf::parse_time_units` (the `cf` feature is enabled for the readers):
//! in version 0.12 it rejects reference dates with a time-zone suffix ("Z", "UTC", "+01:00"),
//! which UDUNITS and CF allow and which real files carry (e.g. "days since
//! 2016-02-01T12:00:00Z", "seconds since 1970-01-01 00:00:00 UTC"), has no weeks, accepts
//! "months" (not a fixed length of time), and maps an unknown calendar to the standard one
//! instead of refusing it. The test `netcdf_reader_cf_rejects_zones` pins the first of these;
//! when it fails, switch to the library.

use pwc_core::error::{Error, Result};

fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = if z >= 0 { z } else { z - 146_096 } / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        _ => 28,
    }
}

/// Parses a date-time "YYYY-MM-DD[(T| )hh[:mm[:ss[.fff]]]][ ][Z|UTC|GMT|+hh[:mm]|-hh[:mm]]" to
/// UTC seconds since 1970-01-01 00:00:00 (s). None if malformed.
pub(super) fn parse_datetime(s: &str) -> Option<f64> {
    let s = s.trim();
    let date_end = s
        .find(|c: char| c == 'T' || c == 't' || c.is_whitespace())
        .unwrap_or(s.len());
    let date = &s[..date_end];
    let mut rest = s[date_end..].trim_start_matches(['T', 't']).trim_start();
    let (neg_year, date_body) = match date.strip_prefix('-') {
        Some(d) => (true, d),
        None => (false, date),
    };
    let parts: Vec<&str> = date_body.split('-').collect();
    if parts.len() != 3
        || parts
            .iter()
            .any(|p| p.is_empty() || !p.chars().all(|c| c.is_ascii_digit()))
    {
        return None;
    }
    let mut y: i64 = parts[0].parse().ok()?;
    if neg_year {
        y = -y;
    }
    let m: i64 = parts[1].parse().ok()?;
    let d: i64 = parts[2].parse().ok()?;
    if !(1..=12).contains(&m) || d < 1 || d > days_in_month(y, m) {
        return None;
    }
    let mut secs = days_from_civil(y, m, d) as f64 * 86_400.0;
    // Time of day.
    let tend = rest
        .find(|c: char| !(c.is_ascii_digit() || c == ':' || c == '.'))
        .unwrap_or(rest.len());
    let time = &rest[..tend];
    if !time.is_empty() {
        let f: Vec<&str> = time.split(':').collect();
        if f.len() > 3 || f.iter().any(|p| p.is_empty()) {
            return None;
        }
        let hh: f64 = f[0].parse().ok()?;
        let mm: f64 = if f.len() > 1 { f[1].parse().ok()? } else { 0.0 };
        let ss: f64 = if f.len() > 2 { f[2].parse().ok()? } else { 0.0 };
        if !(0.0..=24.0).contains(&hh)
            || !(0.0..60.0).contains(&mm)
            || !(0.0..61.0).contains(&ss)
            || hh.fract() != 0.0
            || mm.fract() != 0.0
        {
            return None;
        }
        secs += hh * 3600.0 + mm * 60.0 + ss;
    }
    rest = rest[tend..].trim();
    // Time zone.
    if rest.is_empty()
        || rest.eq_ignore_ascii_case("z")
        || rest.eq_ignore_ascii_case("utc")
        || rest.eq_ignore_ascii_case("gmt")
    {
        return Some(secs);
    }
    let (sign, tz) = match rest.as_bytes()[0] {
        b'+' => (1.0, &rest[1..]),
        b'-' => (-1.0, &rest[1..]),
        // An unsigned offset ("... 00:00:00 00:00", written by some tools) is east of UTC.
        c if c.is_ascii_digit() => (1.0, rest),
        _ => return None,
    };
    let tz = tz.trim();
    let (th, tm): (f64, f64) = if let Some((a, b)) = tz.split_once(':') {
        (a.parse().ok()?, b.parse().ok()?)
    } else if tz.len() == 4 && tz.chars().all(|c| c.is_ascii_digit()) {
        (tz[..2].parse().ok()?, tz[2..].parse().ok()?)
    } else if !tz.is_empty() && tz.len() <= 2 && tz.chars().all(|c| c.is_ascii_digit()) {
        (tz.parse().ok()?, 0.0)
    } else {
        return None;
    };
    // Real offsets run from -12:00 to +14:00, in whole minutes below 60 ("+05:30", "+05:45").
    let most_min = if sign > 0.0 { 14.0 * 60.0 } else { 12.0 * 60.0 };
    if !(th.fract() == 0.0
        && tm.fract() == 0.0
        && (0.0..60.0).contains(&tm)
        && th >= 0.0
        && th * 60.0 + tm <= most_min)
    {
        return None;
    }
    Some(secs - sign * (th * 3600.0 + tm * 60.0))
}

pub use pwc_core::duration::parse_duration_s;

/// Parses an ISO-8601 UTC time such as "2016-02-01T12:00:00Z" (also "2016-02-01 12:00",
/// offsets "+01:00") to seconds since 1970-01-01 00:00:00 UTC (s).
pub fn parse_utc(s: &str) -> Result<f64> {
    parse_datetime(s).ok_or_else(|| {
        Error::input(
            "start_time",
            format!("'{s}' is not an ISO-8601 UTC time; write it like \"2016-02-01T12:00:00Z\""),
        )
    })
}

/// Formats UTC seconds since 1970 (s) as "YYYY-MM-DDThh:mm:ssZ" (rounded to the second).
pub fn format_utc(t_unix_s: f64) -> String {
    if !t_unix_s.is_finite() {
        return format!("{t_unix_s} s since 1970");
    }
    let t = t_unix_s.round() as i64;
    let (days, sod) = (t.div_euclid(86_400), t.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        (sod % 3600) / 60,
        sod % 60
    )
}

/// Parses CF time units `"<unit> since <date-time>"` into (seconds per unit, epoch as UTC seconds
/// since 1970). Units: seconds, minutes, hours, days, weeks (and their abbreviations); months and
/// years are ambiguous in CF and refused.
pub fn parse_cf_time_units(units: &str) -> Result<(f64, f64)> {
    let bad = |m: String| Error::input("model.time units", m);
    let lower = units.to_ascii_lowercase();
    let idx = lower
        .find(" since ")
        .ok_or_else(|| bad(format!("'{units}' is not CF time units of the form '<unit> since <date>' (e.g. 'seconds since 1970-01-01 00:00:00')")))?;
    let unit = lower[..idx].trim();
    let scale = match unit {
        "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
        "min" | "mins" | "minute" | "minutes" => 60.0,
        "h" | "hr" | "hrs" | "hour" | "hours" => 3600.0,
        "d" | "day" | "days" => 86_400.0,
        "week" | "weeks" => 604_800.0,
        "month" | "months" | "year" | "years" | "yr" | "yrs" => {
            return Err(bad(format!("'{units}': '{unit}' are not a fixed length of time; the file must use seconds, minutes, hours or days")))
        }
        _ => return Err(bad(format!("'{units}': unknown time unit '{unit}' (use seconds, minutes, hours or days)"))),
    };
    let epoch = parse_datetime(&units[idx + 7..]).ok_or_else(|| {
        bad(format!(
            "'{units}': cannot read the reference date '{}'",
            units[idx + 7..].trim()
        ))
    })?;
    Ok((scale, epoch))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ocean_time_units() {
        let (s, e) = parse_cf_time_units("seconds since 1970-01-01 00:00:00").unwrap();
        assert_eq!((s, e), (1.0, 0.0));
        let (s, e) = parse_cf_time_units("days since 2016-02-01T12:00:00Z").unwrap();
        assert_eq!((s, e), (86_400.0, 1_454_328_000.0));
        let (s, e) = parse_cf_time_units("hours since 1950-01-01 00:00:00 +01:00").unwrap();
        assert_eq!(s, 3600.0);
        assert_eq!(e, days_from_civil(1950, 1, 1) as f64 * 86_400.0 - 3600.0);
        assert!(parse_cf_time_units("months since 2000-01-01").is_err());
        assert!(parse_cf_time_units("seconds since 2016-02-30").is_err());
        assert_eq!(parse_utc("2016-02-01T12:00:00Z").unwrap(), 1_454_328_000.0);
        // Offsets: real ones only (-12:00 .. +14:00, minutes below 60).
        assert_eq!(
            parse_utc("2016-02-01T17:45:00+05:45").unwrap(),
            1_454_328_000.0
        );
        assert_eq!(
            parse_utc("2016-02-01T02:00:00-1000").unwrap(),
            1_454_328_000.0
        );
        assert_eq!(
            parse_utc("2016-02-01T00:00:00-12:00").unwrap(),
            1_454_328_000.0
        );
        for bad in [
            "+25:00", "+23:99", "-00:60", "+15", "+1.5", "-13:00", "+14:30",
        ] {
            let t = format!("2016-02-01T12:00:00{bad}");
            assert!(parse_utc(&t).is_err(), "{t}");
        }
        assert_eq!(format_utc(1_454_328_000.0), "2016-02-01T12:00:00Z");
        for d in [-800_000i64, -1, 0, 1, 16_832, 2_000_000] {
            let (y, m, dd) = civil_from_days(d);
            assert_eq!(days_from_civil(y, m, dd), d);
        }
    }

    /// The reason this module parses CF units itself (see the module doc).
    #[test]
    fn netcdf_reader_cf_rejects_zones() {
        use netcdf_reader::cf::{parse_time_units, CfCalendar};
        for units in [
            "seconds since 1970-01-01 00:00:00 UTC",
            "days since 2016-02-01T12:00:00Z",
        ] {
            assert!(
                parse_time_units(units, CfCalendar::Standard).is_err(),
                "{units}"
            );
            assert!(parse_cf_time_units(units).is_ok(), "{units}");
        }
    }
}
