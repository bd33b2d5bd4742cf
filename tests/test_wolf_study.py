"""The Wolf sensitivity study (analysis.wolf_study, python -m fullcar_mj.wolfstudy, the claim rows of
fullcar_mj.reproduction.wolf_claims): Lorenz recovered by the settings chosen without the answer, the
spread reported, degenerate settings refused or rejected and never counted, every setting and
estimate saved with metadata. docs/wolf-study.md."""

import json
import math

import numpy as np
import pytest

from analysis.exponents import BITS_PER_NAT
from analysis.validate import ParameterError
from analysis.wolf_study import (LORENZ_LAMBDA1, SettingsGrid, closest_joint, consistent, describe, lorenz_signals,
                                 run_study, summarize)
from fullcar_mj import wolfstudy
from fullcar_mj.shell import cli, output
from fullcar_mj.reproduction import paper
from fullcar_mj.reproduction.wolf_claims import (LORENZ_TOLERANCE, car_grid, consistency_row, joint_row, lorenz_grid,
                                          wolf_rows)
from fullcar_mj.model import COORDINATES

DEFAULTS = dict(sampling="d1", length=math.inf, dim=3, tau=0.1, evolve=0.15, min_scale=1e-3, max_scale=0.1,
                units="ptp", max_angle=0.3)


@pytest.fixture(autouse=True)
def quiet(monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")


@pytest.fixture(scope="module")
def lorenz():
    return lorenz_signals(20_000, 0.01)


def test_lorenz_consistent_settings_recover_the_exponent_and_the_spread_is_reported(lorenz):
    # dimension 2 (below the attractor's 2.06) is in the grid but not reasonable: it is reported in
    # the "all" range, which is wider; the best setting is chosen without the answer, as the one
    # whose x, y and z estimates agree best (every generic observable has the same exponent)
    grid = SettingsGrid(blocks=(dict(dim=(4, 6), tau=(0.1, 0.2), evolve=(0.15, 0.3)), dict(dim=(2,), tau=(0.2,))),
                        defaults=DEFAULTS, samplings={"d1": 1}, reasonable=dict(dim=(3, 8)))
    st = run_study(lorenz, 0.01, grid)
    assert len(st.settings) == 9 and st.ok.all() and st.reasonable.sum() == 8
    best = consistent(st, unit="nats", k=3)
    assert len(best) == 3 and best[0]["cv"] <= best[1]["cv"] <= best[2]["cv"]
    # Wolf's method scatters ~10 % over settings (docs/lyapunov.md): tolerance 15 %, as tests/test_lyapunov.py
    assert best[0]["mean"] == pytest.approx(LORENZ_LAMBDA1, rel=LORENZ_TOLERANCE)
    s = summarize(st, {k: LORENZ_LAMBDA1 for k in "xyz"}, unit="nats")
    for name in "xyz":
        r, a = s[name]["reasonable"], s[name]["all"]
        assert r["n"] == 8 and a["n"] == 9 and a["min"] <= r["min"] < r["max"] <= a["max"]  # the spread is there
        assert r["p05"] <= r["median"] <= r["p95"]
    for name in "xy":
        assert s[name]["closest_reasonable"]["value"] == pytest.approx(LORENZ_LAMBDA1, rel=LORENZ_TOLERANCE)
    # one surrogate test per signal (the grid's default setting), not per setting: Lorenz is deterministic
    assert set(st.determinism) == set("xyz")
    for name in "xyz":
        t = s[name]["determinism"]
        assert t["deterministic"] is True and t["p"] == pytest.approx(0.05) and len(t["surrogate_statistics"]) == 19
        assert t["statistic"] < min(t["surrogate_statistics"]) and t["setting"].startswith("dim 3, tau 0.1 s")
    # the single settings closest to a set of targets, all signals together
    joint = closest_joint(st, {k: LORENZ_LAMBDA1 for k in "xyz"}, unit="nats", k=9)
    assert len(joint) == 9 and [j["rms"] for j in joint] == sorted(j["rms"] for j in joint)
    v = np.array(list(joint[0]["values"].values()))
    assert joint[0]["rms"] == pytest.approx(np.sqrt(np.mean((v - LORENZ_LAMBDA1) ** 2)))
    assert joint[0]["correlation"] is None or -1 <= joint[0]["correlation"] <= 1
    # bits are the same numbers over ln 2
    sb = summarize(st, unit="bits")
    assert sb["x"]["all"]["max"] == pytest.approx(s["x"]["all"]["max"] * BITS_PER_NAT)


def test_degenerate_settings_are_rejected_with_a_reason_and_not_counted(lorenz):
    x = {"x": lorenz["x"][:3000]}
    grid = SettingsGrid(
        blocks=(dict(dim=(3,)),                                   # fine
                dict(dim=(400,), tau=(0.1,)),                     # window 3990 samples >= the 3000 of the series
                dict(sampling=("d10",), tau=(0.05,)),             # a delay below one sample
                dict(sampling=("d10",), tau=(0.2,), evolve=(0.04,)),  # an evolution time of zero samples
                dict(length=(100.0,)),                            # longer than the series
                dict(min_scale=(0.2,), max_scale=(0.1,)),         # min not below max
                dict(dim=(3,), evolve=(3.0,))),                   # too short for 10 evolutions
        defaults=DEFAULTS, samplings={"d1": 1, "d10": 10})
    st = run_study(x, 0.01, grid)
    status = list(st.status[:, 0])
    assert status == ["ok"] + ["rejected"] * 6
    words = ["not shorter than the series", "shorter than one sample", "evolution time 0.04 s is zero samples",
             "exceeds the signal", "min_scale 0.2 is not below max_scale 0.1", "too short for 10 evolutions"]
    for (i, name, why), w in zip(st.rejected(), words, strict=True):
        assert name == "x" and w in why, (why, w)
    assert np.isnan(st.lambda1[1:]).all() and np.isfinite(st.lambda1[0])
    s = summarize(st, {"x": 0.906})
    assert s["x"]["n_ok"] == 1 and s["x"]["n_rejected"] == 6 and s["x"]["all"]["n"] == 1  # never counted
    assert s["x"]["all"]["min"] == s["x"]["all"]["max"] == pytest.approx(st.lambda1_bits[0, 0])


@pytest.mark.parametrize("block, word", [
    (dict(evolve=(0.0,)), "grid axis evolve"),       # an evolution time of zero is no setting at all
    (dict(tau=(-0.1,)), "grid axis tau"),
    (dict(dim=(0,)), "grid axis dim"),
    (dict(dim=(2.5,)), "grid axis dim"),
    (dict(sampling=("hourly",)), "grid axis sampling"),
    (dict(units=("furlongs",)), "grid axis units"),
    (dict(max_angle=(2.0,)), "grid axis max_angle"),
    (dict(colour=(1,)), "grid block axis"),
    (dict(dim=()), "grid axis dim"),
])
def test_invalid_grid_values_raise_naming_the_axis(block, word):
    with pytest.raises(ParameterError, match=word):
        SettingsGrid(blocks=(block,), defaults=DEFAULTS, samplings={"d1": 1})


def test_the_grid_is_a_deduplicated_union_of_blocks_and_names_its_reasonable_subset():
    g = SettingsGrid(blocks=(dict(dim=(3, 4)), dict(dim=(4, 6), tau=(0.1,))), defaults=DEFAULTS,
                     samplings={"d1": 1}, reasonable=dict(dim=(4, 8), units=("ptp",)))
    s = g.settings()
    assert [x.dim for x in s] == [3, 4, 6] and [g.is_reasonable(x) for x in s] == [False, True, True]
    assert describe(s[0], g) == ("dim 3, tau 0.1 s, evolve 0.15 s, scales 0.001-0.1 ptp, angle 0.3, length all, "
                                 "sampling d1")
    assert json.loads(json.dumps(g.asdict()))["defaults"]["length"] is None  # JSON has no infinity
    with pytest.raises(ParameterError, match="absolute"):
        run_study({"x": np.sin(np.arange(100))}, 0.1, SettingsGrid(blocks=(dict(units=("absolute:y",)),),
                                                                   defaults=DEFAULTS, samplings={"d1": 1}))


def test_the_project_grids_are_sized_for_their_fidelity():
    spp, T = 128, 1 / 3.2
    sizes = {f: len(car_grid(f, spp, 960, T).settings()) for f in ("smoke", "quick", "paper")}
    assert sizes["smoke"] < 20 < 100 < sizes["quick"] <= sizes["paper"] < 300, sizes
    g = car_grid("quick", spp, 960, T)
    assert g.samplings == {"rk4": 1, "x8": 8, "strobe": 128} and g.time_unit == T
    ok = [s for s in g.settings() if g.is_reasonable(s)]
    assert ok and all(s.dim >= 4 and not s.units.startswith("absolute") for s in ok)
    assert len(lorenz_grid("quick", 30_000).settings()) < 100


# ------------------------------------------------------------------------------------------------
# the job, end to end, on the smoke grid


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("wolf") / "w"
    rc = cli.run(wolfstudy.main, ["--fidelity", "smoke", "--transient", "5", "--duration", "40",
                                  "--lorenz-samples", "4000", "--out", str(out)])
    assert rc == 0
    return out


def test_job_saves_every_setting_and_estimate_with_metadata(smoke):
    with np.load(smoke / "wolfstudy.npz") as z:
        meta = output.load_meta(z)
        n = z["car_dim"].size
        assert z["car_lambda1"].shape == (n, 7) and list(z["car_signals"]) == list(COORDINATES)
        for axis in ("sampling", "length", "dim", "tau", "evolve", "min_scale", "max_scale", "units", "max_angle"):
            assert z[f"car_{axis}"].shape == (n,) and z[f"lorenz_{axis}"].size == z["lorenz_lambda1"].shape[0]
        assert np.allclose(z["car_lambda1_bits"], z["car_lambda1"] * BITS_PER_NAT, equal_nan=True)
        st = z["car_status"]
        assert (st == "rejected").any() and np.isnan(z["car_lambda1"][st != "ok"]).all()
        assert np.isfinite(z["car_lambda1"][st == "ok"]).all()
        assert np.allclose(z["paper_bits"], [paper.WOLF_BITS[c] for c in COORDINATES])
        nl = z["lorenz_dim"].size
    assert meta["job"] == "wolfstudy" and meta["fidelity"] == "smoke" and meta["window_s"] == [5.0, 45.0]
    assert meta["car_grid"]["samplings"] == {"rk4": 1, "x8": 8, "strobe": 128} and "versions" in meta
    rows = cli_csv(smoke / "wolfstudy.csv")
    assert len(rows) == 7 * n + 3 * nl
    assert {r["status"] for r in rows} <= {"ok", "rejected", "failed"}
    rej = [r for r in rows if r["status"] == "rejected"]
    assert rej and all(r["reason"] and not r["lambda1_bits"] for r in rej)
    summary = json.loads((smoke / "wolfstudy.json").read_text())
    assert summary["meta"]["command"].startswith("python -m fullcar_mj.wolfstudy")
    assert set(summary["coordinates"]) == set(COORDINATES) and len(summary["rows"]) == 7
    assert summary["rejected"]["count"] == len([r for r in rej if r["system"] == "car"])
    lz = summary["lorenz"]
    assert lz["best"] is not None and lz["spread_reasonable"]["n"] > 0 and lz["target_nats"] == 0.906
    from PIL import Image
    with Image.open(smoke / "wolfstudy.png") as im:
        assert json.loads(im.info["Description"])["job"] == "wolfstudy"


def cli_csv(path):
    import csv
    with open(path) as f:
        return list(csv.DictReader(f))


def test_job_rows_read_the_summary(smoke):
    summary = json.loads((smoke / "wolfstudy.json").read_text())
    rows = wolf_rows(summary)
    # each row from the per-coordinate summary it reads, not from the function that wrote "rows"
    for r, c in zip(rows, COORDINATES, strict=True):
        s = summary["coordinates"][c]
        if s["all"]["n"]:
            assert f"{s['all']['min']:.3f}-{s['all']['max']:.3f}" in r[2], (r[2], s["all"])
        want = "agrees" if s.get("target_inside_reasonable") else "close" if s.get("target_inside_all") else \
            "differs" if s["all"]["n"] else "missing"
        assert r[5] == want, (c, r[5], want)
    assert [r[0] for r in rows] == [f"Wolf exponent of {c} (t = 5-45 s)" for c in COORDINATES]
    assert all(r[5] in ("agrees", "close", "differs") for r in rows)
    for extra in (consistency_row(summary), joint_row(summary)):
        assert len(extra) == 6 and extra[5] in ("agrees", "close", "differs") and "bits/s" in extra[2]
    assert summary["lambda1_source"].startswith("Benettin") and summary["lambda1_bits"] > 0


def test_job_options_declare_domains_and_hostile_values_are_one_line_errors(tmp_path, capsys):
    parser = wolfstudy.build_parser()
    opts = [a for a in parser._actions if a.nargs != 0 and a.option_strings and "--help" not in a.option_strings]
    assert all(getattr(a, "domain", None) is not None for a in opts)
    for flag, text in (("--fidelity", "fast"), ("--lorenz-samples", "10"), ("--duration", "0"),
                       ("--lambda1-bits", "nan")):
        rc = cli.run(wolfstudy.main, [flag, text, "--out", str(tmp_path / "x")])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and flag in err, err
    assert cli.run(wolfstudy.main, ["--duration", "3", "--out", str(tmp_path / "x")]) == 2
    assert "20 forcing periods" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------------
# the claim rows on a hand-made summary


def _entry(value, desc):
    return {"value": value, "description": desc}


def _coord(lo, hi, alo, ahi, target, inside_r, inside_a, n=10):
    return {"n_settings": 20, "reasonable": {"n": n, "min": lo, "max": hi, "median": (lo + hi) / 2},
            "all": {"n": 20, "min": alo, "max": ahi, "median": (alo + ahi) / 2}, "target": target,
            "target_inside_reasonable": inside_r, "target_inside_all": inside_a,
            "closest": _entry(alo, "setting A"), "closest_reasonable": _entry(lo, "setting R")}


def test_claim_rows_from_a_hand_made_summary():
    coords = {c: _coord(0.15, 0.25, 0.05, 0.6, paper.WOLF_BITS[c], False, False) for c in COORDINATES}
    coords["z_rl"] = _coord(0.15, 0.6, 0.05, 0.9, 0.501, True, True)
    coords["phi"] = _coord(0.15, 0.25, -0.03, 0.6, 0.001, False, True)
    coords["z_fr"] = {"n_settings": 20, "reasonable": {"n": 0}, "all": {"n": 0}}
    del coords["z_rr"]
    summary = {"window_s": [200.0, 1700.0], "lambda1_bits": 0.196, "coordinates": coords}
    rows = {r[0].split()[3]: r for r in wolf_rows(summary)}
    assert list(rows) == list(COORDINATES)
    assert rows["z_rl"][5] == "agrees" and "within the range" in rows["z_rl"][4] and "setting R" in rows["z_rl"][4]
    assert rows["phi"][5] == "close" and "outside the reasonable set" in rows["phi"][4] and "setting A" in rows["phi"][4]
    assert rows["phi"][3] == "-0.149 bits/s beyond the reasonable range"
    assert rows["theta"][5] == "differs" and "outside every setting tried" in rows["theta"][4]
    assert rows["theta"][3] == "-0.037 bits/s beyond every setting tried"
    assert rows["z_fr"][5] == "missing" and rows["z_rr"][5] == "missing"
    assert rows["z_s"][0] == "Wolf exponent of z_s (t = 200-1700 s)" and rows["z_s"][1] == "0.128 bits/s"
    assert "0.150-0.250 bits/s over 10 reasonable settings" in rows["z_s"][2]
    assert "system's lambda1 is 0.196" in rows["z_s"][4]
    assert all(r[5] == "outside" for r in wolf_rows(None)) and len(wolf_rows(None)) == 7
    assert consistency_row(None)[5] == "outside" and joint_row(None)[5] == "outside"


def test_two_worker_processes_give_the_same_numbers(lorenz):
    grid = SettingsGrid(blocks=(dict(dim=(3, 4), tau=(0.1, 0.2)), dict(sampling=("d10",), tau=(0.05,))),
                        defaults=DEFAULTS, samplings={"d1": 1, "d10": 10})
    sig = {k: v[:5000] for k, v in lorenz.items()}
    a, b = run_study(sig, 0.01, grid), run_study(sig, 0.01, grid, workers=2)
    np.testing.assert_array_equal(a.lambda1, b.lambda1)
    np.testing.assert_array_equal(a.status, b.status)
    assert (a.status == "rejected").sum() == 3 and (b.seconds[a.status == "ok"] > 0).all()
