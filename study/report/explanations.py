"""Why the study's figures differ from the path-planning paper's: one paragraph per difference key of
:func:`ftplan.study.differences` (written from the full 11,000-scenario run)."""

#: Why a figure differs from the paper, per difference key (the findings of the full run; each is
#: only printed when that difference is flagged by :func:`differences` for the data at hand).
EXPLANATIONS = {
    "length_Ms_deg": (
        "Mean length of M_s.  Same protocol, same 2° step.  The closed-form expectation of the length over "
        "x_s ~ U[100, 200] is 1061.0° (README, 'Findings'; tests/solver/manifolds/test_manifolds.py -k table_I), so our figure is that of "
        "the exact pre-image and the paper's is ~1.6 % (3-4 of its std) short.  The std of our per-count means matches "
        "the paper's (4.9 vs 4.97), confirming that its std is that of group means.  Most likely cause: a fixed 2° "
        "tracer cuts corners where the two elbow branches nearly touch (|x| close to 100, the singular radius); ours "
        "detects sharp turns and retraces finer there.  Not the joint-range convention: for 100 < |x_s| <= 200 no "
        "joint reaches ±180° on M_s, so M_s is identical under continuous and [-180°, 180°] joints."
    ),
    "length_Mg_deg": (
        "Mean length of M_g.  The Monte-Carlo expectation for goals drawn as in [ft-path-planning] is 893.7° ± 1.9 (README); the "
        "difference is about one of the paper's std, with the same likely cause as for M_s."
    ),
    "time_Ms_Mg_ms": (
        "Manifold time.  Different hardware (the paper: dual Xeon 2.4 GHz) and tracer (CasADi Newton corrector, "
        "adaptive retracing); wall times here also include waiting for the CPU on a shared machine."
    ),
    "pct_nc": (
        "Share of cases meeting the necessary condition: ours is 13-19 points above the paper's at every obstacle "
        "count (at 0 obstacles 82 % vs 69 %), with a parallel decline.  Checked and ruled out: (1) our NC test agrees "
        "with an independent dense closed-form test of eq. (6) without obstacles "
        "(tests/solver/planning/test_planning.py::test_no_obstacles_nc_iff_start_values_in_goal_projection); (2) the 2 pi lifts of "
        "continuous joints change nothing (400 scenarios at 0 obstacles: 83.5 % with, 83.25 % without lifts); (3) "
        "drawing the goal area-uniformly in the 200-disk instead of at a uniform distance would give 73 % NC, but a "
        "mean M_g length of 838°, contradicting the paper's Table I (883.7°), so the paper's goals are drawn as ours; "
        "(4) fixed joint ranges: see 'Joint-range convention' (they lower the NC share only where pieces of the "
        "manifolds are lost).  NC falls steeply with the goal distance (87 % below 50, 41 % above 150), so a paper "
        "protocol with more distant goals or a stricter (sampled) intersection test would show lower shares; the "
        "paper gives neither.  Unexplained; reported as a finding."
    ),
    "pct_Ms_nc": (
        "Share of M_s meeting the NC, over the NC cases: ours is 1.8 x the paper's without obstacles and 5.6 x with "
        "20.  Ours counts free M_s samples meeting eq. (6) with *any* free goal arc, over all M_s samples; the "
        "paper does not state its normalisation.  A growing ratio with the obstacle count is what counting against a "
        "single gamma_g (the first found) instead of every free arc would give, since obstacles cut M_g into more "
        "arcs; this is a hypothesis, not checked against the paper."
    ),
    "t_nc_sat": (
        "NC time.  Ours evaluates eq. (6) for every (theta_s, gamma_g) pair at once (vectorised numpy, including the "
        "% of M_s figure, which the paper excluded), while the paper scanned start samples one at a time; different "
        "hardware."
    ),
    "t_nc_not_sat": (
        "NC time (not satisfied).  Ours is one vectorised evaluation of all pairs (sub-millisecond, independent of "
        "the outcome); the paper scanned every start sample in a loop (~5 ms)."
    ),
    "pct_surface_found": (
        "Share of NC cases where a surface is found: ours is higher (about 90 % over all counts, 88 % without the "
        "obstacle-free count where it is 100 % by construction) and declines with the obstacle count (95 % at 2, "
        "79 % at 20) where the paper reports it 'relatively independent'.  Our surfaces are *proven* collision-free "
        "(every triangle by the lever-arm box test with subdivision, every goal-segment correction by a clearance "
        "bound), which can only lower the share; what raises it is the pair order (shortest window first, diverse "
        "start samples), under which the first pair succeeds in most cases (1.2 pairs per surface found).  The "
        "paper's std (2.58) is smaller than ours over counts (6.4) because ours trends with the count."
    ),
    "pct_linear_paths": (
        "Share of straight paths on S: 99.998 % (3 of 6173 surfaces use a quadratic path) vs the paper's 99.63 %.  "
        "The planner does not try a fan whose straight paths are blocked for more than 25 % of its nodes "
        "(max_quadratic_share; 'too_many_blocked_paths' is the most frequent rejection) and prefers short windows, "
        "so the surfaces it finds are nearly always straight fans; the paper tried quadratic paths for every "
        "blocked node."
    ),
    "time_surface_s": (
        "Time to compute S: ours in Table III vs 1.16 s.  Vectorised numpy proofs, compiled kinematics kernels and the "
        "first pair usually succeeding; different hardware.  A speed difference, not a different result."
    ),
    "time_no_surface_s": (
        "Time to not find S.  Ours stops after max_pairs = 50 pairs (median 36 pairs tried) or the time budget, "
        "cheap rejections first (goal-segment corrections, too many blocked paths); the paper exhausted all NC pairs."
    ),
    "pct_paths_0": (
        "Cases with a path, 0 obstacles: equals the NC share at 0 obstacles (every NC case has a surface without obstacles); see '% cases NC'."
    ),
    "pct_paths_20": (
        "Cases with a path, 20 obstacles: ours follows from our NC share and surface share at 20 obstacles (44 % x "
        "79 %).  The paper's 15 % does not follow from its own tables (24.8 % NC x 84.23 % = 20.9 %) unless its surface "
        "share at 20 obstacles is ~60 %, which contradicts 'relatively independent of the number of obstacles'."
    ),
    "time_no_path_s": (
        "Mean time when no path exists (NC fails): ours in the table above, dominated by the manifold step; the "
        "paper's 0.2 s is its hardware and implementation."
    ),
    "time_surface_found_s": "Mean total time with a surface found: see 'Time to compute S'.",
    "time_undetermined_s": ("Mean time when NC holds but no surface is found (including time-budget stops): see 'Time to not find S'."),
}
