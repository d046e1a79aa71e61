//! The histogram of a volume's values: what the transfer-function editors draw, what
//! `volslice inspect` summarises, and what places the default transfer function.

use crate::scene::volume::Volume;

/// A histogram of a volume's values in equal bins over its value range.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// Counts per bin.
    pub counts: Vec<u64>,
    /// Value range the bins span.
    pub range: (f64, f64),
    /// One bin per integer value (from [`Histogram::of_values`]): quantiles are exact values.
    pub integer: bool,
}

impl Histogram {
    /// `bins` (at least 1) equal bins over the volume's value range; a constant volume fills
    /// the first.
    pub fn of(volume: &Volume, bins: usize) -> Histogram {
        let bins = bins.max(1);
        let (lo, hi) = volume.value_range();
        let mut counts = vec![0u64; bins];
        let data = volume.data();
        let scale = if hi > lo {
            bins as f64 / (hi - lo)
        } else {
            0.0
        };
        for i in 0..data.len() {
            let b = ((data.get(i) - lo) * scale) as usize;
            counts[b.min(bins - 1)] += 1;
        }
        Histogram {
            counts,
            range: (lo, hi),
            integer: false,
        }
    }

    /// One bin per value for integer samples (u8, u16, i16: at most 65536 bins), so that
    /// [`quantile`](Histogram::quantile) is exact; [`Histogram::of`] with `bins` for f32.
    pub fn of_values(volume: &Volume, bins: usize) -> Histogram {
        use crate::scene::volume::ScalarType;
        if volume.data().scalar_type() == ScalarType::F32 {
            return Histogram::of(volume, bins);
        }
        let (lo, hi) = volume.value_range();
        let n = (hi - lo) as usize + 1;
        let mut counts = vec![0u64; n];
        let data = volume.data();
        for i in 0..data.len() {
            counts[(data.get(i) - lo) as usize] += 1;
        }
        Histogram {
            counts,
            range: (lo, hi),
            integer: true,
        }
    }

    /// Samples counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Width of one bin in data units (1 for an integer histogram).
    pub fn bin_width(&self) -> f64 {
        if self.integer {
            return 1.0;
        }
        (self.range.1 - self.range.0) / self.counts.len() as f64
    }

    /// The value below which a fraction `q` in `[0, 1]` of the samples lie: for an integer
    /// histogram the smallest sample value with at least that fraction at or below it (exact),
    /// otherwise interpolated linearly within its bin (so within one
    /// [`bin_width`](Histogram::bin_width) of the exact quantile). `q` outside `[0, 1]` is
    /// clamped.
    pub fn quantile(&self, q: f64) -> f64 {
        let (lo, hi) = self.range;
        let total = self.total();
        if total == 0 || hi <= lo {
            return lo;
        }
        let target = q.clamp(0.0, 1.0) * total as f64;
        if self.integer {
            let mut below = 0.0;
            for (b, &c) in self.counts.iter().enumerate() {
                below += c as f64;
                if below >= target && c > 0 {
                    return lo + b as f64;
                }
            }
            return hi;
        }
        let width = self.bin_width();
        let mut below = 0.0;
        for (b, &c) in self.counts.iter().enumerate() {
            let c = c as f64;
            if below + c >= target && c > 0.0 {
                let f = ((target - below) / c).clamp(0.0, 1.0);
                return (lo + (b as f64 + f) * width).min(hi);
            }
            below += c;
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::volume::ScalarData;

    #[test]
    fn quantiles_within_a_bin() {
        // 0, 1, ..., 999 once each.
        let v = Volume::new(
            [10, 10, 10],
            [1.0; 3],
            ScalarData::F32((0..1000).map(|i| i as f32).collect()),
        )
        .unwrap();
        let h = Histogram::of(&v, 100);
        assert_eq!(h.total(), 1000);
        for q in [0.0, 0.01, 0.25, 0.5, 0.99, 1.0] {
            let exact = q * 999.0;
            assert!(
                (h.quantile(q) - exact).abs() <= h.bin_width(),
                "q {q}: {} vs {exact}",
                h.quantile(q)
            );
        }
        let c = Volume::new([2, 1, 1], [1.0; 3], ScalarData::U8(vec![7, 7])).unwrap();
        assert_eq!(Histogram::of(&c, 8).quantile(0.5), 7.0);
        // Integer samples: exact order statistics, one bin per value.
        let u = Volume::new([5, 1, 1], [1.0; 3], ScalarData::I16(vec![-3, 9, 0, 0, 2])).unwrap();
        let h = Histogram::of_values(&u, 8);
        assert_eq!(h.counts.len(), 13);
        assert_eq!(
            [0.0, 0.2, 0.5, 0.6, 0.8, 1.0].map(|q| h.quantile(q)),
            [-3.0, -3.0, 0.0, 0.0, 2.0, 9.0]
        );
    }
}
