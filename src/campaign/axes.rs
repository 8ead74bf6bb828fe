//! The values of each axis (lists, ranges, seeded random and Latin-hypercube samples) and
//! the cases they make: a grid (first axis outermost), or zipped.

use super::spec::{AxisSpec, CampaignFile, RangeSpec, SampleSpec};

/// SplitMix64 (Steele, Lea, Flood 2014): samples must come out the same from the same seed
/// on every machine and with every crate version, for shards and for `--resume`. A fixed
/// ten-line algorithm guarantees that; a general RNG crate does not promise it across
/// versions.
struct SplitMix64(u64);

impl SplitMix64 {
    fn new(seed: u64, stream: u64) -> Self {
        SplitMix64(seed ^ stream.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03))
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }
}

/// 12 significant digits: 0.1 + 2 x 0.1 is written 0.3, not 0.30000000000000004.
fn tidy(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    format!("{v:.11e}").parse().unwrap_or(v)
}

/// Maps u in [0, 1] onto min..max (linearly or in the logarithm).
fn scale(u: f64, min: f64, max: f64, log: bool) -> f64 {
    tidy(if log {
        (min.ln() + u * (max.ln() - min.ln())).exp()
    } else {
        min + u * (max - min)
    })
}

fn range_values(r: &RangeSpec) -> Vec<f64> {
    if r.steps == 1 {
        return vec![r.from];
    }
    (0..r.steps)
        .map(|i| scale(i as f64 / (r.steps - 1) as f64, r.from, r.to, r.log))
        .collect()
}

fn random_values(s: &SampleSpec, rng: &mut SplitMix64) -> Vec<f64> {
    (0..s.count)
        .map(|_| scale(rng.unit(), s.min, s.max, s.log))
        .collect()
}

/// One stratum per sample, in a random order: every one of `count` equal bins of the axis
/// holds exactly one sample.
fn latin_hypercube_values(s: &SampleSpec, rng: &mut SplitMix64) -> Vec<f64> {
    let n = s.count;
    let mut strata: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        strata.swap(i, rng.below(i + 1));
    }
    strata
        .into_iter()
        .map(|k| scale((k as f64 + rng.unit()) / n as f64, s.min, s.max, s.log))
        .collect()
}

/// The values of axis `index` of the campaign (random streams per axis, from the seed).
pub fn axis_values(axis: &AxisSpec, index: usize, seed: u64) -> Vec<toml::Value> {
    let mut rng = SplitMix64::new(seed, index as u64);
    let floats = if let Some(v) = &axis.values {
        return v.clone();
    } else if let Some(r) = &axis.range {
        range_values(r)
    } else if let Some(s) = &axis.random {
        random_values(s, &mut rng)
    } else if let Some(s) = &axis.latin_hypercube {
        latin_hypercube_values(s, &mut rng)
    } else {
        vec![]
    };
    floats.into_iter().map(toml::Value::Float).collect()
}

/// One case before resolution: its base scenario and the value of every axis.
#[derive(Debug, Clone, PartialEq)]
pub struct CasePoint {
    /// Index into the campaign's `scenarios`.
    pub scenario: usize,
    /// `values[i]` is axis i's value.
    pub values: Vec<toml::Value>,
}

/// A dimension of the design: axes whose values go together (one axis, the Latin-hypercube
/// group, or every axis when zipped), with their common length.
struct Dimension {
    axes: Vec<usize>,
    len: usize,
}

fn dimensions(c: &CampaignFile, values: &[Vec<toml::Value>]) -> Result<Vec<Dimension>, String> {
    let mut dims: Vec<Dimension> = Vec::new();
    let mut lhs_dim: Option<usize> = None;
    for (i, a) in c.axes.iter().enumerate() {
        if a.latin_hypercube.is_some() && !c.zip {
            match lhs_dim {
                Some(d) => dims[d].axes.push(i),
                None => {
                    lhs_dim = Some(dims.len());
                    dims.push(Dimension {
                        axes: vec![i],
                        len: values[i].len(),
                    });
                }
            }
        } else {
            dims.push(Dimension {
                axes: vec![i],
                len: values[i].len(),
            });
        }
    }
    if c.zip && !dims.is_empty() {
        let len = dims[0].len;
        if let Some(bad) = dims.iter().find(|d| d.len != len) {
            return Err(format!(
                "zip = true needs every axis to have the same number of values: `{}` has {}, `{}` has {}",
                c.axes[dims[0].axes[0]].path, len, c.axes[bad.axes[0]].path, bad.len
            ));
        }
        return Ok(vec![Dimension {
            axes: (0..c.axes.len()).collect(),
            len,
        }]);
    }
    Ok(dims)
}

/// Every case of the campaign, in order: base scenarios outermost, then the axes as listed
/// (the first axis varies slowest).
pub fn expand(c: &CampaignFile) -> Result<Vec<CasePoint>, String> {
    let values: Vec<Vec<toml::Value>> = c
        .axes
        .iter()
        .enumerate()
        .map(|(i, a)| axis_values(a, i, c.seed))
        .collect();
    let dims = dimensions(c, &values)?;
    let per_scenario: usize = dims.iter().map(|d| d.len).product();
    let mut cases = Vec::with_capacity(per_scenario * c.scenarios.len());
    for scenario in 0..c.scenarios.len() {
        for n in 0..per_scenario {
            let mut point = vec![toml::Value::Boolean(false); c.axes.len()];
            let mut rest = n;
            for d in dims.iter().rev() {
                let k = rest % d.len;
                rest /= d.len;
                for &a in &d.axes {
                    point[a] = values[a][k].clone();
                }
            }
            cases.push(CasePoint {
                scenario,
                values: point,
            });
        }
    }
    Ok(cases)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign(text: &str) -> CampaignFile {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn ranges_are_tidy_and_log_ranges_geometric() {
        let r = RangeSpec {
            from: 0.1,
            to: 0.5,
            steps: 5,
            log: false,
        };
        assert_eq!(range_values(&r), vec![0.1, 0.2, 0.3, 0.4, 0.5]);
        let r = RangeSpec {
            from: 0.01,
            to: 1.0,
            steps: 3,
            log: true,
        };
        assert_eq!(range_values(&r), vec![0.01, 0.1, 1.0]);
    }

    #[test]
    fn grid_order_first_axis_slowest_and_scenarios_outermost() {
        let c = campaign(
            "name='x'\nscenarios=['a.toml','b.toml']\n[[axes]]\npath='p'\nvalues=[1,2]\n[[axes]]\npath='q'\nvalues=['u','v','w']\n",
        );
        let cases = expand(&c).unwrap();
        assert_eq!(cases.len(), 12);
        let show = |p: &CasePoint| format!("{}{}{}", p.scenario, p.values[0], p.values[1]);
        let got: Vec<String> = cases.iter().take(4).map(show).collect();
        assert_eq!(got, ["01\"u\"", "01\"v\"", "01\"w\"", "02\"u\""]);
        assert_eq!(cases[6].scenario, 1);
    }

    #[test]
    fn zip_pairs_values_and_needs_equal_lengths() {
        let c = campaign(
            "name='x'\nscenarios=['a.toml']\nzip=true\n[[axes]]\npath='p'\nvalues=[1,2]\n[[axes]]\npath='q'\nvalues=[3,4]\n",
        );
        let cases = expand(&c).unwrap();
        assert_eq!(cases.len(), 2);
        assert_eq!(
            cases[1].values,
            vec![toml::Value::Integer(2), toml::Value::Integer(4)]
        );
        let c = campaign(
            "name='x'\nscenarios=['a.toml']\nzip=true\n[[axes]]\npath='p'\nvalues=[1,2]\n[[axes]]\npath='q'\nvalues=[3]\n",
        );
        assert!(expand(&c).unwrap_err().contains("same number of values"));
    }

    #[test]
    fn random_samples_are_seeded_and_within_bounds() {
        let text = "name='x'\nscenarios=['a.toml']\nseed=SEED\n[[axes]]\npath='p'\nrandom={min=2.0,max=3.0,count=50}\n";
        let a = expand(&campaign(&text.replace("SEED", "1"))).unwrap();
        let b = expand(&campaign(&text.replace("SEED", "1"))).unwrap();
        let c = expand(&campaign(&text.replace("SEED", "2"))).unwrap();
        assert_eq!(a, b, "same seed, same samples");
        assert_ne!(a, c, "another seed, other samples");
        for p in &a {
            let v = p.values[0].as_float().unwrap();
            assert!((2.0..3.0).contains(&v), "{v}");
        }
    }

    #[test]
    fn latin_hypercube_fills_every_stratum_once_and_goes_together() {
        let c = campaign(
            "name='x'\nscenarios=['a.toml']\nseed=3\n[[axes]]\npath='p'\nlatin_hypercube={min=0.0,max=1.0,count=10}\n[[axes]]\npath='q'\nlatin_hypercube={min=10.0,max=20.0,count=10}\n[[axes]]\npath='r'\nvalues=[1,2]\n",
        );
        let cases = expand(&c).unwrap();
        assert_eq!(cases.len(), 20, "one 10-point design x 2 values of r");
        for axis in 0..2 {
            let (lo, hi) = if axis == 0 { (0.0, 1.0) } else { (10.0, 20.0) };
            let mut strata: Vec<usize> = cases
                .iter()
                .step_by(2)
                .map(|p| ((p.values[axis].as_float().unwrap() - lo) / (hi - lo) * 10.0) as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>(), "axis {axis}");
        }
    }
}
