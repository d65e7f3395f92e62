"""The physics gates: the oracle lifts nearly everything, random nearly nothing, baselines between.

These run full paired comparisons (about a minute on 2 cores). Every number is measured here,
from the simulated state; nothing is assumed.
"""


from graspbench.running.runner import run
from graspbench.running.store import load

POLICIES = ["oracle", "centroid-pca", "antipodal-depth", "random"]


def _rates(tmp_path, suite, trials):
    out = run(suite, POLICIES, trials, seed=0, workers=2, out=tmp_path / suite, progress=False)
    df = load(out)
    assert len(df) == trials * len(POLICIES)
    assert (df.groupby("policy").size() == trials).all()
    rates = df.groupby("policy")["success"].mean().to_dict()
    # success is decided from the state: every success lifted, held and did not slip
    ok = df[df.success]
    assert (ok.lift_m > 0.08).all() and (ok.slip_m < 0.01).all() and (ok.turn_deg < 15).all()
    assert (ok.failure == "").all() and (df[~df.success].failure != "").all()
    # a broken harness must not hide behind the rates: no errors, no diverged simulations
    assert not df.failure.isin(["error", "sim_unstable"]).any(), df[df.failure.isin(["error", "sim_unstable"])]
    return rates, df


def test_gates_ur5_wrist_single_ur5(tmp_path):
    rates, df = _rates(tmp_path, "ur5-wrist-single", 60)
    assert rates["oracle"] >= 0.95
    assert rates["random"] <= 0.15
    for p in ("centroid-pca", "antipodal-depth"):
        assert rates["random"] < rates[p] <= rates["oracle"], rates
    # cycle times in seconds, as on a real arm (Duan et al. 2025: 4-5 s without a hold; ours holds 2 s)
    assert 5.0 < df[df.success].cycle_s.mean() < 10.0


def test_gates_rm65_kinect_single(tmp_path):
    rates, _ = _rates(tmp_path, "rm65-kinect-single", 50)
    assert rates["oracle"] >= 0.90
    assert rates["random"] <= 0.15
    for p in ("centroid-pca", "antipodal-depth"):
        assert rates["random"] < rates[p] <= rates["oracle"], rates
