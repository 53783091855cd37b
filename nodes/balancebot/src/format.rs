//! How numbers are written in tables, CSV files and report sentences: one place, so that the
//! same value reads the same everywhere. Minus signs in prose are typographic (`−`); tables and
//! CSV keep ASCII `-` so that they parse.

use plant_sim::linearize::Complex;

/// A table cell: three decimals, `—` for a value that is missing or not finite, and never
/// `-0.000` (a value that rounds to zero prints without a sign).
pub fn cell(value: Option<f64>) -> String {
    match value {
        Some(v) if v.is_finite() => {
            // `+ 0.0` turns −0.0 into 0.0
            let text = format!("{:.3}", v + 0.0);
            if text == "-0.000" {
                "0.000".to_string()
            } else {
                text
            }
        }
        _ => "—".to_string(),
    }
}

/// [`cell`] of a value that is there.
pub fn fixed3(v: f64) -> String {
    cell(Some(v))
}

/// Up to six decimals with trailing zeros dropped (`0.2`, `1.05`, `12`), empty for a value that
/// is missing or not finite: numbers as a CSV file or a parameter holds them.
pub fn trimmed(value: Option<f64>) -> String {
    match value {
        Some(v) if v.is_finite() => {
            let text = format!("{:.6}", v + 0.0);
            let text = text.trim_end_matches('0').trim_end_matches('.').to_string();
            if text == "-0" { "0".into() } else { text }
        }
        _ => String::new(),
    }
}

/// [`trimmed`] of a value that is there.
pub fn trim(v: f64) -> String {
    trimmed(Some(v))
}

/// A value as the paper prints it, with a real minus sign.
pub fn paper_number(v: f64) -> String {
    trim(v).replace('-', "−")
}

/// `v` with `digits` significant digits, minus sign as −.
pub fn sig(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let magnitude = v.abs().log10().floor() as i32;
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{:.*}", decimals, v).replace('-', "−")
}

/// [`sig`] with an explicit `+` on positive values.
pub fn signed(v: f64, digits: usize) -> String {
    if v > 0.0 {
        format!("+{}", sig(v, digits))
    } else {
        sig(v, digits)
    }
}

/// `decimals` fixed decimals, minus sign as −, no `−0.00`.
pub fn sig_fixed(v: f64, decimals: usize) -> String {
    let text = format!("{:.*}", decimals, v + 0.0);
    let zero = format!("-{:.*}", decimals, 0.0);
    if text == zero {
        text[1..].to_string()
    } else {
        text.replace('-', "−")
    }
}

/// A length given in metres, written in centimetres with two decimals.
pub fn cm(v_m: f64) -> String {
    format!("{} cm", sig_fixed(v_m * 100.0, 2))
}

/// A time in seconds, or that there is none.
pub fn opt_s(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("{} s", sig_fixed(v, 2)),
        None => "none within the run".into(),
    }
}

/// `a`, `a and b`, `a, b and c`.
pub fn list_and(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

/// `{+13.84, 0, −5.894 ± 1.2j}`: eigenvalues, largest real part first, conjugate pairs once.
pub fn eigen_list(values: &[Complex]) -> String {
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    let mut parts = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let c = sorted[i];
        if c.im.abs() < 1e-9 {
            parts.push(signed(c.re, 4));
            i += 1;
        } else {
            parts.push(format!("{} ± {}j", signed(c.re, 4), sig(c.im.abs(), 4)));
            // skip the conjugate
            i += 2;
        }
    }
    format!("{{{}}}", parts.join(", "))
}

/// `YYYYMMDDTHHMMSSZ` (UTC), for folder names that sort by time.
pub fn utc_timestamp(time: std::time::SystemTime) -> String {
    chrono::DateTime::<chrono::Utc>::from(time)
        .format("%Y%m%dT%H%M%SZ")
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn cells_have_three_decimals_and_no_negative_zero() {
        assert_eq!(cell(Some(-0.0001)), "0.000");
        assert_eq!(cell(Some(1.23456)), "1.235");
        assert_eq!(cell(None), "—");
        assert_eq!(cell(Some(f64::NAN)), "—");
    }

    #[test]
    fn trimmed_numbers_drop_trailing_zeros() {
        assert_eq!(trim(0.2), "0.2");
        assert_eq!(trim(12.0), "12");
        assert_eq!(trim(-0.0000001), "0");
        assert_eq!(trimmed(None), "");
    }

    #[test]
    fn significant_digits() {
        assert_eq!(sig(-0.02253, 3), "−0.0225");
        assert_eq!(sig(44.38, 3), "44.4");
        assert_eq!(signed(13.835, 4), "+13.84");
    }

    #[test]
    fn timestamps_are_utc_calendar_dates() {
        let at = |s: u64| std::time::UNIX_EPOCH + Duration::from_secs(s);
        assert_eq!(utc_timestamp(at(0)), "19700101T000000Z");
        assert_eq!(utc_timestamp(at(951_782_400)), "20000229T000000Z");
        assert_eq!(utc_timestamp(at(1_767_225_599)), "20251231T235959Z");
    }
}
