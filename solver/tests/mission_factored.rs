//! The factored module descriptor means exactly its product written out
//! (`docs/mission-format.md`): random missions, each module written once as `quality`
//! and `consumption` lists and once as the `outcomes` rows of their product (written
//! here one input quality at a time, not as the loader expands it), must solve to the
//! same value and the same policy, bit for bit. Modules that are not products stay
//! `outcomes` rows in both files, so the two forms also meet in one file.

use std::fmt::Write;

use proptest::prelude::*;
use rover_model::mission::parse_str;
use rover_model::Grid;
use rover_solver::solve::solve_plan;

/// One list's row: `from` (None: every input quality), output quality (quality rows)
/// or use (consumption rows), probability.
#[derive(Debug, Clone)]
struct Row {
    from: Option<(usize, usize)>,
    q: usize,
    use_: Vec<u64>,
    p: f64,
}

#[derive(Debug, Clone)]
enum Descriptor {
    Factored {
        quality: Vec<Row>,
        consumption: Vec<Row>,
    },
    /// Plain outcome rows (`q` and `use_` both meaningful), applying to every input
    /// quality.
    Outcomes(Vec<Row>),
}

#[derive(Debug, Clone)]
struct Case {
    nq: usize,
    resources: Vec<(u64, u64)>,
    /// Activities: reward per quality, levels of modules.
    activities: Vec<(Vec<f64>, Vec<Vec<Descriptor>>)>,
    plan: Vec<(usize, f64)>,
}

/// Probabilities of `n` rows summing to 1 (within rounding), some of them 0.
fn distribution(n: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(prop_oneof![1 => Just(0.0), 6 => 0.05f64..1.0], n).prop_map(|mut w| {
        if w.iter().all(|&x| x == 0.0) {
            w[0] = 1.0;
        }
        let t: f64 = w.iter().sum();
        w.iter().map(|x| x / t).collect()
    })
}

/// A list's rows: the input qualities cut into 1-3 consecutive ranges, each with its
/// own 1-3 rows (`from` omitted when a range is all of them); `item` draws a row's
/// output quality or use.
fn list<T: Strategy<Value = (usize, Vec<u64>)> + Clone>(
    nq: usize,
    item: T,
) -> impl Strategy<Value = Vec<Row>> {
    prop::collection::btree_set(1..nq.max(2), 0..=2.min(nq - 1))
        .prop_flat_map(move |cuts| {
            let mut bounds = vec![0];
            bounds.extend(cuts.into_iter().filter(|&c| c < nq));
            bounds.push(nq);
            bounds.dedup();
            let ranges: Vec<(usize, usize)> = bounds.windows(2).map(|w| (w[0], w[1] - 1)).collect();
            let item = item.clone();
            ranges
                .into_iter()
                .map(move |(lo, hi)| {
                    (1usize..=3)
                        .prop_flat_map({
                            let item = item.clone();
                            move |n| (prop::collection::vec(item.clone(), n), distribution(n))
                        })
                        .prop_map(move |(items, ps)| {
                            let from = (lo > 0 || hi + 1 < nq).then_some((lo, hi));
                            items
                                .into_iter()
                                .zip(ps)
                                .map(|((q, use_), p)| Row { from, q, use_, p })
                                .collect::<Vec<_>>()
                        })
                })
                .collect::<Vec<_>>()
        })
        .prop_map(|parts| parts.into_iter().flatten().collect())
}

fn descriptor(nq: usize, nres: usize) -> impl Strategy<Value = Descriptor> {
    let uses = prop::collection::vec(0u64..12, nres);
    let quality = list(nq, (0..nq, Just(Vec::new())));
    let consumption = list(nq, (Just(0usize), uses.clone()));
    let outcomes = (1usize..=3)
        .prop_flat_map(move |n| {
            (
                prop::collection::vec((0..nq, uses.clone()), n),
                distribution(n),
            )
        })
        .prop_map(|(items, ps)| {
            Descriptor::Outcomes(
                items
                    .into_iter()
                    .zip(ps)
                    .map(|((q, use_), p)| Row {
                        from: None,
                        q,
                        use_,
                        p,
                    })
                    .collect(),
            )
        });
    prop_oneof![
        4 => (quality, consumption).prop_map(|(quality, consumption)| Descriptor::Factored { quality, consumption }),
        1 => outcomes,
    ]
}

fn case() -> impl Strategy<Value = Case> {
    (
        2usize..=5,
        prop::collection::vec((0u64..=30, 1u64..=3), 1..=2),
    )
        .prop_flat_map(|(nq, resources)| {
            let nres = resources.len();
            let activity = (
                prop::collection::vec(0.0f64..10.0, nq),
                prop::collection::vec(prop::collection::vec(descriptor(nq, nres), 1..=3), 1..=3),
            );
            prop::collection::vec(activity, 1..=2).prop_flat_map(move |activities| {
                let n = activities.len();
                let resources = resources.clone();
                prop::collection::vec((0..n, 0.0f64..3.0), 1..=3).prop_map(move |plan| Case {
                    nq,
                    resources: resources.clone(),
                    activities: activities.clone(),
                    plan,
                })
            })
        })
}

fn from_key(from: Option<(usize, usize)>) -> String {
    match from {
        None => String::new(),
        Some((lo, hi)) => format!("from = [{lo}, {hi}], "),
    }
}

fn applies(row: &Row, q: usize) -> bool {
    row.from.is_none_or(|(lo, hi)| lo <= q && q <= hi)
}

fn uses(u: &[u64]) -> String {
    u.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The mission text; factored modules as their lists (`factored`) or as the product
/// written out one input quality at a time.
fn text(c: &Case, factored: bool) -> String {
    let mut s = format!("name = \"case\"\nquality_levels = {}\n", c.nq);
    for (k, (initial, step)) in c.resources.iter().enumerate() {
        let _ = write!(
            s,
            "\n[[resource]]\nname = \"r{k}\"\ninitial = {initial}\nstep = {step}\n"
        );
    }
    for (a, (reward, levels)) in c.activities.iter().enumerate() {
        let reward: Vec<String> = reward.iter().map(|x| format!("{x:?}")).collect();
        let _ = write!(
            s,
            "\n[[activity]]\nname = \"a{a}\"\nreward = [{}]\n",
            reward.join(", ")
        );
        for modules in levels {
            s.push_str("\n[[activity.level]]\n");
            for d in modules {
                s.push_str("\n[[activity.level.module]]\n");
                match d {
                    Descriptor::Outcomes(rows) => {
                        s.push_str("outcomes = [\n");
                        for r in rows {
                            let _ = writeln!(
                                s,
                                "  {{ q = {}, p = {:?}, use = [{}] }},",
                                r.q,
                                r.p,
                                uses(&r.use_)
                            );
                        }
                        s.push_str("]\n");
                    }
                    Descriptor::Factored {
                        quality,
                        consumption,
                    } if factored => {
                        s.push_str("quality = [\n");
                        for r in quality {
                            let _ = writeln!(
                                s,
                                "  {{ {}q = {}, p = {:?} }},",
                                from_key(r.from),
                                r.q,
                                r.p
                            );
                        }
                        s.push_str("]\nconsumption = [\n");
                        for r in consumption {
                            let _ = writeln!(
                                s,
                                "  {{ {}p = {:?}, use = [{}] }},",
                                from_key(r.from),
                                r.p,
                                uses(&r.use_)
                            );
                        }
                        s.push_str("]\n");
                    }
                    Descriptor::Factored {
                        quality,
                        consumption,
                    } => {
                        s.push_str("outcomes = [\n");
                        for q in 0..c.nq {
                            for qr in quality.iter().filter(|r| applies(r, q)) {
                                for cr in consumption.iter().filter(|r| applies(r, q)) {
                                    let _ = writeln!(
                                        s,
                                        "  {{ from = {q}, q = {}, p = {:?}, use = [{}] }},",
                                        qr.q,
                                        qr.p * cr.p,
                                        uses(&cr.use_)
                                    );
                                }
                            }
                        }
                        s.push_str("]\n");
                    }
                }
            }
        }
    }
    for (a, w) in &c.plan {
        let _ = write!(s, "\n[[plan]]\nactivity = \"a{a}\"\nweight = {w:?}\n");
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]
    #[test]
    fn factored_file_solves_as_its_product(c in case()) {
        let (ft, ot) = (text(&c, true), text(&c, false));
        let f = parse_str(&ft, "factored.toml").map_err(|e| TestCaseError::fail(format!("{e}\n{ft}")))?;
        let o = parse_str(&ot, "outcomes.toml").map_err(|e| TestCaseError::fail(format!("{e}\n{ot}")))?;
        let grid = Grid::new(&f);
        let (sf, so) = (solve_plan(&f, &grid), solve_plan(&o, &grid));
        for (vf, vo) in sf.v_star.iter().zip(&so.v_star) {
            let (bf, bo): (Vec<u64>, Vec<u64>) =
                (vf.iter().map(|x| x.to_bits()).collect(), vo.iter().map(|x| x.to_bits()).collect());
            prop_assert_eq!(bf, bo);
        }
        prop_assert_eq!(&sf.policies, &so.policies);
        prop_assert_eq!(sf.states, so.states);
    }
}
