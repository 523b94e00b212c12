"""The content-addressed cache: a changed input, data file byte or source file is a new key;
a corrupt or foreign entry is recomputed, never returned; the off switch computes everything."""

import shutil
from pathlib import Path

import control
import numpy as np
import pytest

from avi_helpers import cache
from avi_helpers.realization import first_order_ss, frequency_response
from avi_helpers.subject import load_subject


@pytest.fixture(autouse=True)
def cache_on(monkeypatch):
    """The test session runs with the cache off; these tests are about it."""
    monkeypatch.delenv(cache.ENV_OFF, raising=False)


@pytest.fixture
def counter():
    calls = []

    def compute(value=1.0):
        def f():
            calls.append(value)
            return {"x": np.arange(5.0) * value, "ss": control.ss([[-value]], [[1.0]], [[2.0]], [[0.5]])}
        return f
    return calls, compute


def _only_entry(d):
    (p,) = [q for q in Path(d).glob("*.pkl")]
    return p


def test_hit_returns_what_was_stored(tmp_path, counter):
    calls, compute = counter
    a = cache.cached("thing", {"p": 1.0}, compute(), directory=tmp_path)
    b = cache.cached("thing", {"p": 1.0}, compute(), directory=tmp_path)
    assert len(calls) == 1
    assert np.array_equal(a["x"], b["x"]) and b["x"] is not a["x"]
    assert all(np.array_equal(getattr(a["ss"], m), getattr(b["ss"], m)) for m in "ABCD")
    assert [e.status for e in cache.events()[-2:]] == ["miss", "hit"]


def test_changed_parameter_is_a_new_entry(tmp_path, counter):
    calls, compute = counter
    for p in (1.0, 1.0 + 2**-52, 1, "1.0", [1.0], {"q": 1.0}):
        cache.cached("thing", {"p": p}, compute(), directory=tmp_path)
    assert len(calls) == 6 and len(list(tmp_path.glob("*.pkl"))) == 6
    assert cache.fingerprint({"a": 1, "b": 2}) == cache.fingerprint({"b": 2, "a": 1})
    assert cache.fingerprint(np.zeros(3)) != cache.fingerprint(np.zeros(3, dtype=np.float32))
    assert cache.fingerprint(np.zeros((2, 3))) != cache.fingerprint(np.zeros((3, 2)))


def test_changed_data_file_byte_is_a_new_entry(tmp_path, counter):
    calls, compute = counter
    data = tmp_path / "model.bin"
    data.write_bytes(b"\x00" * 1000)
    d = tmp_path / "c"
    cache.cached("thing", {"file": data}, compute(), directory=d)
    cache.cached("thing", {"file": data}, compute(), directory=d)
    assert len(calls) == 1
    raw = bytearray(data.read_bytes())
    raw[617] = 1
    data.write_bytes(bytes(raw))
    cache.cached("thing", {"file": data}, compute(), directory=d)
    assert len(calls) == 2
    with pytest.raises(ValueError, match="does not exist"):
        cache.fingerprint(tmp_path / "missing.npz")


def test_changed_source_file_is_a_new_key(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    shutil.copytree(cache.PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(cache, "PACKAGE_DIR", pkg)
    k0 = cache.entry_key("thing", {"p": 1})
    assert cache.entry_key("thing", {"p": 1}) == k0
    src = pkg / "engine" / "assembly.py"
    src.write_text(src.read_text() + "\n# one more line\n")
    k1 = cache.entry_key("thing", {"p": 1})
    assert k1 != k0
    (pkg / "new_module.py").write_text("x = 1\n")
    assert cache.entry_key("thing", {"p": 1}) not in (k0, k1)


def test_prune_removes_the_entries_of_other_code_versions(tmp_path, counter, monkeypatch):
    """Entries written by another version of the package's source are removed with their lock
    files, as are entries whose header cannot be read; the current version's entries stay and
    are still found."""
    calls, compute = counter
    pkg = tmp_path / "pkg"
    shutil.copytree(cache.PACKAGE_DIR, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(cache, "PACKAGE_DIR", pkg)
    d = tmp_path / "c"
    cache.cached("thing", {"p": 1}, compute(1.0), directory=d)
    cache.cached("other", {"p": 2}, compute(2.0), directory=d)
    old = sorted(d.glob("*.pkl"))
    (pkg / "engine" / "assembly.py").write_text((pkg / "engine" / "assembly.py").read_text() + "\n# changed\n")
    cache.cached("thing", {"p": 1}, compute(1.0), directory=d)        # the new version's entry
    assert len(calls) == 3 and len(list(d.glob("*.pkl"))) == 3
    (d / "junk-0123.pkl").write_bytes(b"not a header\n")
    size = sum(p.stat().st_size for p in old) + len(b"not a header\n")
    assert cache.prune(d) == (3, size)
    (kept,) = d.glob("*.pkl")
    assert kept not in old and sorted(q.name for q in d.iterdir()) == [kept.name, kept.name + ".lock"]
    cache.cached("thing", {"p": 1}, compute(1.0), directory=d)
    assert len(calls) == 3 and cache.events()[-1].status == "hit"
    assert cache.prune(d) == (0, 0) and cache.prune(tmp_path / "none") == (0, 0)


@pytest.mark.parametrize("damage", ["payload", "truncate", "header", "foreign"])
def test_corrupt_or_foreign_entry_is_recomputed(tmp_path, counter, damage):
    calls, compute = counter
    cache.cached("thing", {"p": 2.0}, compute(2.0), directory=tmp_path)
    path = _only_entry(tmp_path)
    raw = bytearray(path.read_bytes())
    if damage == "payload":
        raw[-20] ^= 0xFF
    elif damage == "truncate":
        raw = raw[: len(raw) // 2]
    elif damage == "header":
        raw[:10] = b"not json!!"
    else:          # a valid entry of another key, moved under this name
        cache.cached("thing", {"p": 3.0}, compute(3.0), directory=tmp_path / "other")
        raw = bytearray(_only_entry(tmp_path / "other").read_bytes())
    path.write_bytes(bytes(raw))
    out = cache.cached("thing", {"p": 2.0}, compute(2.0), directory=tmp_path)
    assert np.array_equal(out["x"], np.arange(5.0) * 2.0) and calls[-1] == 2.0
    assert cache.events()[-1].status == "recomputed" and cache.events()[-1].reason
    # the rewritten entry verifies again
    again = cache.cached("thing", {"p": 2.0}, compute(2.0), directory=tmp_path)
    assert cache.events()[-1].status == "hit" and np.array_equal(again["x"], out["x"])


def test_check_rejects_a_stored_product(tmp_path, counter):
    calls, compute = counter
    version = iter(range(1, 10))
    make = lambda: {"version": next(version)}
    cache.cached("thing", {}, make, directory=tmp_path)                     # version 1 stored
    newer = lambda o: o["version"] > 1
    out = cache.cached("thing", {}, make, directory=tmp_path, check=newer)
    assert out == {"version": 2} and cache.events()[-1].status == "recomputed"
    assert cache.cached("thing", {}, make, directory=tmp_path, check=newer) == {"version": 2}
    assert cache.events()[-1].status == "hit"
    with pytest.raises(ValueError, match="fails its check"):
        cache.cached("other", {}, compute(), directory=tmp_path, check=lambda o: False)
    assert not list(tmp_path.glob("other-*.pkl"))


def test_off_switch_computes_and_writes_nothing(tmp_path, counter, monkeypatch):
    calls, compute = counter
    monkeypatch.setenv(cache.ENV_OFF, "1")
    assert not cache.enabled()
    for _ in range(2):
        cache.cached("thing", {}, compute(), directory=tmp_path)
    assert len(calls) == 2 and not list(tmp_path.iterdir())
    assert cache.events()[-1].status == "off"
    monkeypatch.setenv(cache.ENV_OFF, "0")
    assert cache.enabled()


def test_cache_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "x"))
    assert cache.cache_dir() == tmp_path / "x"
    monkeypatch.delenv(cache.ENV_DIR)
    monkeypatch.setenv("AVI_REPRO_INTERACTIVE_OUTPUT", str(tmp_path / "lab"))
    assert cache.cache_dir() == tmp_path / "lab" / "cache"


def test_bad_names_and_inputs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="entry name"):
        cache.cached("../escape", {}, lambda: 1, directory=tmp_path)
    with pytest.raises(TypeError, match="cannot key"):
        cache.cached("thing", {"f": object()}, lambda: 1, directory=tmp_path)
    with pytest.raises(TypeError, match="callable"):
        cache.cached("thing", {}, 1, directory=tmp_path)
    with pytest.raises(TypeError, match="cannot be cached"):
        cache.cached("thing", {}, lambda: (lambda: 1), directory=tmp_path)


def test_statespace_keeps_its_second_order_structure():
    """A model from first_order_ss keeps the link to its M, C, K through the cache, so its
    frequency response is computed the same way (bit for bit)."""
    s = load_subject(use_cache=False)
    g = s.plants["force_flex"]
    back = cache.loads(cache.dumps(g))
    w = 2 * np.pi * np.geomspace(1, 2000, 300)
    assert np.array_equal(frequency_response(back, w), frequency_response(g, w))
    assert back.input_labels == g.input_labels and back.name == g.name


def test_subject_is_cached_and_keyed_on_its_inputs(tmp_path, monkeypatch):
    from avi_helpers.engine import load_parameters
    from avi_helpers.structures import EXAMPLE_FILE

    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path))
    a = load_subject()
    b = load_subject()
    assert cache.events()[-1].status == "hit" and a is not b
    fresh = load_subject(use_cache=False)
    for k in ("force_flex", "force_rigid", "accel_flex", "accel_rigid"):
        assert all(np.array_equal(getattr(b.plants[k], m), getattr(fresh.plants[k], m)) for m in "ABCD")
    assert b.design_source is b.plants["force_rigid"]
    p = load_parameters()
    p["gravity"]["value"] = 9.80
    load_subject(params=p)
    assert cache.events()[-1].status == "miss"
    load_subject(n_flex=12)
    assert cache.events()[-1].status == "miss"
    copy = tmp_path / "plate.npz"
    shutil.copy(EXAMPLE_FILE, copy)
    u = load_subject(copy)
    assert cache.events()[-1].status == "miss" and u.tag == "plate.npz"
    ref = first_order_ss(u.system, "force")
    assert u.plants["force_flex"].nstates == ref.nstates
    load_subject(copy)
    assert cache.events()[-1].status == "hit"
    with np.load(copy) as z:
        arrays = dict(z)
    arrays["K_data"] = arrays["K_data"] * (1 + 1e-9)
    np.savez(copy, **arrays)
    changed = load_subject(copy)
    assert cache.events()[-1].status == "miss"
    assert not np.array_equal(np.asarray(changed.plants["force_flex"].A), np.asarray(u.plants["force_flex"].A))


def test_monte_carlo_is_cached_on_its_inputs(tmp_path, monkeypatch):
    from avi_helpers import uncertainty as unc

    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path))
    family = unc.ParametricFamily(subframe="rigid")
    F = {"k": control.ss([[-300.0]], [[1.0]], [[200.0]], [[0.5]])}
    kw = dict(n=3, spread=0.2, seed=5, n_band=20, n_wide=30)
    fresh = unc.monte_carlo(family, F, use_cache=False, **kw)
    first = unc.monte_carlo(family, F, **kw)
    again = unc.monte_carlo(family, F, **kw)
    assert (first.extra["cache"], again.extra["cache"]) == ("miss", "hit")
    for r in (first, again):
        for a in ("factors", "stable", "max_real_pole", "min_damping", "s_band_max_db", "s_peak_db"):
            assert np.array_equal(getattr(r, a), getattr(fresh, a), equal_nan=True), a
    F2 = {"k": control.ss([[-300.0]], [[1.0]], [[200.0]], [[0.5 + 1e-12]])}
    assert unc.monte_carlo(family, F2, **kw).extra["cache"] == "miss"
    assert unc.monte_carlo(family, F, **dict(kw, seed=6)).extra["cache"] == "miss"
    p = family.params
    other = unc.ParametricFamily(p, subframe="rigid", bushings=["RHS", "LHS"])
    assert unc.monte_carlo(other, F, **kw).extra["cache"] == "miss"


def test_two_processes_share_one_computation(tmp_path):
    """While one process computes an entry, another asking for the same key waits and reads it."""
    import subprocess
    import sys

    log = tmp_path / "computed.txt"
    code = ("import os, sys, time\n"
            "os.environ.pop('AVI_REPRO_NO_CACHE', None)\n"
            "from avi_helpers.cache import cached, events\n"
            f"def work():\n    open({str(log)!r}, 'a').write('x')\n    time.sleep(1.5)\n    return 42\n"
            f"v = cached('shared', {{'k': 1}}, work, directory={str(tmp_path / 'c')!r})\n"
            "print(v, events()[-1].status)\n")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = sorted(p.communicate(timeout=120)[0].split() for p in procs)
    assert all(p.returncode == 0 for p in procs)
    assert log.read_text() == "x"
    assert outs == [["42", "hit"], ["42", "miss"]]
