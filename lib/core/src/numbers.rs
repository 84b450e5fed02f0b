//! Numbers as a reader of a report wants them.
//!
//! A result with a standard error is stated as the GUM recommends (JCGM 100, 7.2.6): the
//! uncertainty to two significant digits and the value to the same decimal place, so that
//! neither claims digits the other does not support. Other figures get a fixed number of
//! significant digits, in plain decimals where that stays short and with an exponent beyond.

/// `value` and its standard error `se`, each as text: `se` to two significant digits and
/// `value` to the same decimal place (`with_se(18.203457, 0.0012345)` is `("18.2035",
/// "0.0012")`). A standard error that is zero or not finite says nothing about the digits:
/// the value then gets six significant digits and the error is written as it is.
pub fn with_se(value: f64, se: f64) -> (String, String) {
    if !(se.is_finite() && se > 0.0 && value.is_finite()) {
        return (sig(value, 6), sig(se, 2));
    }
    let decimals = decimals_for(se);
    if decimals > 6 {
        // Beyond six decimals the zeros hide the digits: both get an exponent, the value as
        // many significant digits as reach the error's second one (at most the 17 an f64 holds).
        let magnitude = |v: f64| v.abs().log10().floor() as i32;
        let digits = if value == 0.0 {
            1
        } else {
            (magnitude(value) - magnitude(round_sig(se, 2)) + 2).clamp(1, 17)
        };
        return (sig(value, digits as usize), sig(se, 2));
    }
    (
        format!("{value:.decimals$}"),
        format!("{:.decimals$}", round_sig(se, 2)),
    )
}

/// The decimal places that show `se` to two significant digits (none for 10 and above).
fn decimals_for(se: f64) -> usize {
    let exp = round_sig(se, 2).log10().floor() as i32;
    (1 - exp).max(0) as usize
}

/// `v` rounded to `n` significant digits, through the decimal formatter, so that no power of
/// ten is formed (one would overflow for a subnormal `v`, or underflow for a huge one).
fn round_sig(v: f64, n: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let digits = usize::try_from(n.max(1) - 1).unwrap_or(0);
    format!("{v:.digits$e}").parse().unwrap_or(v)
}

/// `v` to `n` significant digits (at least one): plain decimals for magnitudes from 1e-4 to
/// below 1e6, an exponent (`2.9e-7`) outside them; 0 is `0`, and the non-finite as Rust
/// writes them.
pub fn sig(v: f64, n: usize) -> String {
    let n = n.max(1);
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return v.to_string();
    }
    let r = round_sig(v, n as i32);
    let exp = r.abs().log10().floor() as i32;
    if (-4..6).contains(&exp) {
        let decimals = (n as i32 - 1 - exp).max(0) as usize;
        format!("{r:.decimals$}")
    } else {
        format!("{:.*e}", n - 1, r)
    }
}

/// A time or a duration in seconds, to the millisecond.
pub fn seconds(t: f64) -> String {
    format!("{t:.3}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The GUM's own example (JCGM 100, 7.2.2: m_s = 100.021 47 g, u_c = 0.35 mg) and the
    /// cases where rounding the error carries into a new digit (0.0996 is 0.10, not 0.100).
    #[test]
    fn an_error_gets_two_digits_and_the_value_its_decimals() {
        assert_eq!(
            with_se(100.02147, 0.00035),
            ("100.02147".into(), "0.00035".into())
        );
        assert_eq!(
            with_se(18.203457, 0.0012345),
            ("18.2035".into(), "0.0012".into())
        );
        assert_eq!(with_se(2.5, 0.0996), ("2.50".into(), "0.10".into()));
        assert_eq!(with_se(-12.3456, 0.5), ("-12.35".into(), "0.50".into()));
        assert_eq!(with_se(12345.6, 37.0), ("12346".into(), "37".into()));
        assert_eq!(with_se(1.0, 0.0), ("1.00000".into(), "0".into()));
        assert_eq!(with_se(1.0, f64::NAN), ("1.00000".into(), "NaN".into()));
        // Small values get exponents rather than runs of zeros.
        assert_eq!(
            with_se(-0.000049853, 0.00000022),
            ("-4.985e-5".into(), "2.2e-7".into())
        );
        assert_eq!(with_se(1.0, 1e-9), ("1.0000000000".into(), "1.0e-9".into()));
    }

    #[test]
    fn significant_digits_stay_short() {
        assert_eq!(sig(28.114999994637444, 4), "28.11");
        assert_eq!(sig(0.004999999999046318, 3), "0.00500");
        assert_eq!(sig(2.9117e-7, 3), "2.91e-7");
        assert_eq!(sig(-1234567.0, 2), "-1.2e6");
        assert_eq!(sig(0.0, 3), "0");
        assert_eq!(sig(9.9996, 3), "10.0");
        assert_eq!(seconds(0.004999999999046318), "0.005");
        // Magnitudes at the edges of f64 keep their digits.
        assert_eq!(sig(4.9e-320, 2), "4.9e-320");
        assert_eq!(sig(1.7e308, 2), "1.7e308");
        assert_eq!(with_se(1.0, 3.3e-320).1, "3.3e-320");
    }
}
