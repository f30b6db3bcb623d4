"""The Python module against the CLI: same inputs, same numbers (threads and dtype pinned).

Run by CTest (python_module) with PYTHONPATH=build/python and TEST3R_CLI set; skipped when the
module was not built.
"""

import json
import os
import pathlib
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

test3r = pytest.importorskip("test3r")

ROOT = pathlib.Path(os.environ.get("TEST3R_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
CLI = os.environ.get("TEST3R_CLI", str(ROOT / "build" / "test3r"))
RANDOM_CONFIG = ROOT / "configs" / "small_random.json"
BUNDLED = ROOT / "models" / "test3r_small"
SIZE = 64  # small network input: fast tests


def run_cli(*args):
    r = subprocess.run([CLI, *map(str, args)], capture_output=True, text=True,
                       env={**os.environ, "OMP_WAIT_POLICY": "PASSIVE"})
    assert r.returncode == 0, r.stderr
    return r.stdout


def write_bmp(path, rgb):
    """A 24-bit BMP (no numpy image library here): rows bottom-up, BGR, padded to 4 bytes."""
    h, w, _ = rgb.shape
    row = (3 * w + 3) // 4 * 4
    pixels = np.zeros((h, row), np.uint8)
    pixels[:, : 3 * w] = rgb[::-1, :, ::-1].reshape(h, 3 * w)
    header = struct.pack("<2sIHHI", b"BM", 54 + pixels.size, 0, 0, 54)
    info = struct.pack("<IiiHHIIiiII", 40, w, h, 1, 24, 0, pixels.size, 2835, 2835, 0, 0)
    pathlib.Path(path).write_bytes(header + info + pixels.tobytes())


def write_ply(path, points):
    pts = np.asarray(points, np.float32)
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\n"
            "property float x\nproperty float y\nproperty float z\nend_header\n" % len(pts))
    pathlib.Path(path).write_bytes(head.encode() + pts.tobytes())


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    d = tmp_path_factory.mktemp("samples")
    run_cli("sample-images", "--out", d)
    return [d / "view1.png", d / "view2.png"]


@pytest.fixture(scope="module")
def synth_views(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    run_cli("synth", "--out", d, "--views", 3, "--width", 64, "--height", 48, "--threads", 1)
    return sorted((d / "scene_000" / "seq-01").glob("frame-*.color.png"))


@pytest.fixture(scope="module")
def demo_views(tmp_path_factory):
    """The demo's held-out scene (DemoOptions: seed 4242, pastel, 5 views, focal 1.2-1.6 widths) at
    the bundled model's input size."""
    d = tmp_path_factory.mktemp("demo_scene")
    run_cli("synth", "--out", d, "--scenes", 1, "--views", 5, "--seed", 4242, "--style", "pastel",
            "--focal-range", "1.2,1.6", "--width", 128, "--height", 96, "--threads", 1)
    return sorted((d / "scene_000" / "seq-01").glob("frame-*.color.png"))


@pytest.fixture(scope="module")
def random_model():
    return test3r.Model(random_init=str(RANDOM_CONFIG), dtype="fp32", threads=1)


@pytest.fixture(scope="module")
def bundled_model():
    return test3r.Model(weights=BUNDLED, dtype="fp32", threads=1)


def test_model_properties(random_model):
    c = random_model.config
    assert c["enc_depth"] == 4 and c["enc_embed_dim"] == 192
    assert random_model.num_parameters > 0
    assert random_model.prompts is None
    assert random_model.dtype == "fp32"
    # The default, auto: bf16 only on CPUs with native bf16 (the CLI prints the same choice).
    cli = run_cli("bench", "--random-init", RANDOM_CONFIG, "--size", SIZE, "--iters", 1, "--json")
    auto = test3r.Model(random_init=str(RANDOM_CONFIG), threads=1)
    assert auto.dtype == json.loads(cli)["dtype"] and auto.dtype in ("fp32", "bf16")


def test_infer_equals_cli_bit_for_bit(random_model, samples, tmp_path):
    run_cli("infer", "--random-init", RANDOM_CONFIG, "--dtype", "fp32", "--threads", 1,
            "--size", SIZE, *samples, "--out", tmp_path)
    out = random_model.infer(samples[0], str(samples[1]), size=SIZE)
    assert sorted(out) == ["conf_1", "conf_2", "pts3d_1", "pts3d_2"]
    for name, value in out.items():
        cli = np.load(tmp_path / f"{name}.npy")
        assert value.dtype == np.float32 and value.shape == cli.shape, name
        assert np.array_equal(value, cli), name


def test_numpy_input_equals_path_input(random_model, tmp_path):
    yy, xx = np.mgrid[0:60, 0:80]
    first = np.stack([xx * 3, yy * 4, (xx + yy) * 2], -1).astype(np.uint8)
    second = np.ascontiguousarray(first[:, ::-1])
    write_bmp(tmp_path / "a.bmp", first)
    write_bmp(tmp_path / "b.bmp", second)
    from_paths = random_model.infer(tmp_path / "a.bmp", tmp_path / "b.bmp", size=SIZE)
    from_arrays = random_model.infer(first, second, size=SIZE)
    for name in from_paths:
        assert np.array_equal(from_paths[name], from_arrays[name]), name


def test_reconstruct_equals_cli(bundled_model, synth_views, tmp_path):
    run_cli("reconstruct", "--weights", BUNDLED, "--dtype", "fp32", "--threads", 1, "--size", SIZE,
            "--niter", 5, "--no-viewer", *synth_views, "--out", tmp_path / "cli")
    scene = test3r.reconstruct(bundled_model, synth_views, size=SIZE, niter=5)
    cams = json.loads((tmp_path / "cli" / "cameras.json").read_text())["images"]
    assert len(scene.pts3d) == len(cams) == 3
    assert not scene.used_pair_viewer and len(scene.loss_curve) == 5
    focals = np.array([c["focal"] for c in cams])
    poses = np.array([c["cam_to_world"] for c in cams])
    np.testing.assert_allclose(scene.focals, focals, rtol=0, atol=1e-6)
    np.testing.assert_allclose(scene.cams_to_world, poses, rtol=0, atol=1e-6)
    np.testing.assert_allclose(scene.intrinsics[:, 0, 0], focals, rtol=0, atol=1e-6)
    assert scene.depth[0].shape == scene.conf[0].shape == scene.masks[0].shape
    assert scene.rgb[0].dtype == np.uint8 and scene.pts3d[0].shape[-1] == 3

    files = scene.export(tmp_path / "py", viewer=False)
    cli_files = sorted(str(p.relative_to(tmp_path / "cli")) for p in (tmp_path / "cli").rglob("*")
                       if p.is_file() and p.name != ".test3r-outputs.json")
    assert sorted(files) == cli_files
    for i in range(3):
        np.testing.assert_array_equal(np.load(tmp_path / "py" / "depth" / f"{i:03d}.npy"),
                                      np.load(tmp_path / "cli" / "depth" / f"{i:03d}.npy"))

    # The mesh export: the CLI's --mesh files; a bad voxel is refused before anything is written.
    files = scene.export(tmp_path / "mesh", viewer=False, mesh=True)
    assert "mesh.ply" in files and "mesh.glb" in files
    assert (tmp_path / "mesh" / "mesh.ply").stat().st_size > 0
    for voxel in (-1.0, float("nan")):
        with pytest.raises(test3r.Error, match="mesh_voxel"):
            scene.export(tmp_path / "bad", mesh=True, mesh_voxel=voxel)
    with pytest.raises(test3r.Error, match="--mesh-voxel 1e\\+09 is too large"):
        scene.export(tmp_path / "bad", mesh=True, mesh_voxel=1e9)
    assert not (tmp_path / "bad").exists()


def test_tune_and_reconstruct_with_test3r_on_the_demo_scene_match_cli(bundled_model, demo_views,
                                                                      tmp_path):
    ttt = ["--ttt-epochs", 1, "--max-triplets", 6, "--ttt-lr", 1e-4]
    out = run_cli("reconstruct", "--weights", BUNDLED, "--dtype", "fp32", "--threads", 1,
                  "--niter", 20, "--no-viewer", "--ttt", *ttt, "--save-prompts",
                  tmp_path / "cli.safetensors", *demo_views, "--out", tmp_path / "cli")
    scene = test3r.reconstruct(bundled_model, demo_views, niter=20, ttt=True, ttt_epochs=1,
                               max_triplets=6, ttt_lr=1e-4)
    # The model keeps the scene's tuned prompts (as after tune()): those the CLI saved.
    cli_prompts = test3r.Prompts.load(tmp_path / "cli.safetensors").tokens
    assert np.array_equal(bundled_model.prompts.tokens, cli_prompts)
    bundled_model.clear_prompts()
    cams = json.loads((tmp_path / "cli" / "cameras.json").read_text())["images"]
    assert len(cams) == 5 and scene.depth[0].shape == (96, 128)
    np.testing.assert_allclose(scene.focals, [c["focal"] for c in cams], rtol=0, atol=1e-6)
    np.testing.assert_allclose(scene.cams_to_world, [c["cam_to_world"] for c in cams], rtol=0,
                               atol=1e-6)
    before, after = scene.ttt_consistency
    line = next(l for l in out.splitlines() if l.startswith("consistency"))
    assert f"before {before:.5g}" in line and f"after {after:.5g}" in line, line
    assert after < before

    # tune() alone: the prompts of `test3r tune` and of reconstruct --save-prompts, bit for bit.
    run_cli("tune", "--weights", BUNDLED, "--dtype", "fp32", "--threads", 1, "--epochs", 1,
            "--max-triplets", 6, "--lr", 1e-4, *demo_views, "--out", tmp_path / "tune.safetensors")
    prompts = bundled_model.tune(demo_views, epochs=1, max_triplets=6, lr=1e-4)
    try:
        for cli in ("tune.safetensors", "cli.safetensors"):
            assert np.array_equal(prompts.tokens, test3r.Prompts.load(tmp_path / cli).tokens), cli
        assert np.array_equal(bundled_model.prompts.tokens, prompts.tokens)
    finally:
        bundled_model.clear_prompts()


def test_metrics_equal_cli(tmp_path):
    rng = np.random.default_rng(0)
    gt = rng.uniform(-1, 1, (300, 3)).astype(np.float32)
    gt[:, 2] = 0.1 * np.sin(3 * gt[:, 0])
    pred = (gt + rng.normal(0, 0.01, gt.shape)).astype(np.float32)
    write_ply(tmp_path / "pred.ply", pred)
    write_ply(tmp_path / "gt.ply", gt)
    run_cli("metrics", "--pred", tmp_path / "pred.ply", "--gt", tmp_path / "gt.ply", "--json",
            tmp_path / "m.json")
    cli = json.loads((tmp_path / "m.json").read_text())
    py = test3r.metrics(pred, gt, icp_threshold=0.1)
    assert sorted(py) == sorted(cli)
    for key, value in cli.items():
        assert py[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key


def test_tune_prompts_save_load_and_match_cli(random_model, samples, tmp_path):
    prompts = random_model.tune(samples, epochs=1, prompt_length=2, size=SIZE, lr=1e-3)
    try:
        assert prompts.variant == "deep" and prompts.tokens.shape == (4, 2, 192)
        assert prompts.num_triplets > 0 and len(prompts.losses) == prompts.num_triplets
        prompts.save(tmp_path / "p.safetensors")
        loaded = test3r.Prompts.load(tmp_path / "p.safetensors")
        assert np.array_equal(loaded.tokens, prompts.tokens)
        test3r.Prompts.load(tmp_path / "p.safetensors", model=random_model)
        random_model.clear_prompts()
        random_model.set_prompts(loaded)
        out = random_model.infer(*samples, size=SIZE)
        run_cli("infer", "--random-init", RANDOM_CONFIG, "--dtype", "fp32", "--threads", 1,
                "--size", SIZE, "--load-prompts", tmp_path / "p.safetensors", *samples,
                "--out", tmp_path / "cli")
        assert np.array_equal(out["pts3d_1"], np.load(tmp_path / "cli" / "pts3d_1.npy"))
    finally:
        random_model.clear_prompts()
    assert random_model.prompts is None


def test_tune_memory_modes_give_the_same_prompts(random_model, synth_views):
    # Distinct sources: with src1 == src2 the two pointmaps agree up to rounding and the L1
    # gradient is rounding noise, which differs between any two schedules.
    tuned = {}
    try:
        for memory in ("low", "fast"):
            tuned[memory] = random_model.tune(synth_views, epochs=1, prompt_length=2, size=SIZE,
                                              lr=1e-3, max_triplets=4, distinct_sources=True,
                                              memory=memory)
    finally:
        random_model.clear_prompts()
    assert np.allclose(tuned["low"].tokens, tuned["fast"].tokens, rtol=1e-4, atol=1e-6)
    assert np.allclose(tuned["low"].losses, tuned["fast"].losses, rtol=1e-5)


def test_errors(random_model, samples, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.png"):
        random_model.infer(tmp_path / "missing.png", samples[0])
    with pytest.raises(FileNotFoundError, match="no_model_here"):
        test3r.Model(weights=tmp_path / "no_model_here")
    with pytest.raises(test3r.Error, match=r"^lr -1: must be in \(0, 1\]"):
        random_model.tune(samples, lr=-1, size=SIZE)
    with pytest.raises(ValueError, match=r"^ttt_epochs 0: must be in \[1, 10000\]"):
        test3r.reconstruct(random_model, samples, ttt=True, ttt_epochs=0)
    with pytest.raises(test3r.Error, match="memory bogus: expected low or fast"):
        random_model.tune(samples, memory="bogus", size=SIZE)
    with pytest.raises(ValueError, match=r"^ttt_memory bogus: expected low or fast"):
        test3r.reconstruct(random_model, samples, ttt=True, ttt_memory="bogus")
    with pytest.raises(ValueError, match="uint8"):
        random_model.infer(np.zeros((8, 8, 3), np.float32), samples[0])
    with pytest.raises(ValueError, match="Nx3"):
        test3r.metrics(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(test3r.Error, match=r"\(1x1\): smaller than one 16x16 patch"):
        random_model.infer(np.zeros((1, 1, 3), np.uint8), samples[0], size=SIZE)
    assert issubclass(test3r.Error, ValueError)


def _rss_kib():
    for line in pathlib.Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    pytest.skip("no /proc/self/status")


def test_no_leak_over_200_infer_calls(random_model):
    yy, xx = np.mgrid[0:48, 0:64]
    first = np.stack([xx * 3, yy * 4, (xx + yy) * 2], -1).astype(np.uint8)
    second = np.ascontiguousarray(first[::-1])
    for _ in range(20):  # warm-up: allocator pools and caches
        random_model.infer(first, second, size=SIZE)
    before = _rss_kib()
    for _ in range(200):
        random_model.infer(first, second, size=SIZE)
    growth = _rss_kib() - before
    print(f"RSS growth over 200 infer calls: {growth} KiB")
    assert growth < 16 * 1024, f"RSS grew by {growth} KiB over 200 calls"


def test_progress_callback_and_bool(random_model, samples, capfd):
    seen = []
    random_model.tune(samples, epochs=1, prompt_length=2, size=SIZE, max_triplets=2,
                      progress=lambda *a: seen.append(a))
    random_model.clear_prompts()
    assert seen and seen[-1][0] == "ttt" and seen[-1][1] == seen[-1][2] == 2
    test3r.reconstruct(random_model, samples, size=SIZE, progress=True)
    assert "inference" in capfd.readouterr().err


def test_an_exception_in_progress_stops_the_work(bundled_model, synth_views):
    def stop(stage, done, total, loss):
        if stage == "alignment" and done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        test3r.reconstruct(bundled_model, synth_views, size=SIZE, niter=50, progress=stop)
    scene = test3r.reconstruct(bundled_model, synth_views, size=SIZE, niter=2)
    assert len(scene.loss_curve) == 2


def test_ctrl_c_stops_the_alignment_at_the_next_iteration(synth_views):
    """A real SIGINT (no progress callback) during a long alignment raises KeyboardInterrupt."""
    script = f"""
import os, signal, threading, time, test3r
# A shell that starts a job in the background (e.g. `nohup ... &`) hands it SIGINT ignored, and
# Python then installs no handler: the test is about the module, so take Python's default back.
signal.signal(signal.SIGINT, signal.default_int_handler)
model = test3r.Model(weights={str(BUNDLED)!r}, dtype="fp32", threads=1)
threading.Timer(2.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
start = time.perf_counter()
try:
    test3r.reconstruct(model, {[str(p) for p in synth_views]!r}, size={SIZE}, niter=1000000)
except KeyboardInterrupt:
    print(f"interrupted after {{time.perf_counter() - start:.1f}} s")
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "interrupted after" in r.stdout, r.stdout + r.stderr
    print(r.stdout.strip())


def _raise_at(stage_name, at, exception=KeyboardInterrupt):
    """A progress callback that raises at the first report of `stage_name` with done >= at."""
    def progress(stage, done, total, loss):
        if stage == stage_name and done >= at:
            raise exception("raised by the progress callback")
    return progress


def _same_outputs(a, b):
    return sorted(a) == sorted(b) and all(np.array_equal(a[k], b[k]) for k in a)


TUNE = dict(epochs=1, prompt_length=2, size=SIZE, lr=1e-2, max_triplets=4, accum=1)


def test_an_interrupted_tune_leaves_the_prompts_exactly_as_before(random_model, synth_views):
    pair = (synth_views[0], synth_views[1])
    plain = random_model.infer(*pair, size=SIZE)
    try:
        # No prompts before: none after, and infer gives what it gave.
        with pytest.raises(KeyboardInterrupt):
            random_model.tune(synth_views, progress=_raise_at("ttt", 3), **TUNE)
        assert random_model.prompts is None
        assert _same_outputs(random_model.infer(*pair, size=SIZE), plain)
        # Earlier prompts (another length): exactly those after an interrupt or any other error.
        earlier = random_model.tune(synth_views, **{**TUNE, "prompt_length": 3})
        with_earlier = random_model.infer(*pair, size=SIZE)
        assert not _same_outputs(with_earlier, plain)
        for exception in (KeyboardInterrupt, RuntimeError):
            with pytest.raises(exception, match="raised by the progress callback"):
                random_model.tune(synth_views, progress=_raise_at("ttt", 3, exception), **TUNE)
            assert random_model.prompts.length == 3
            assert np.array_equal(random_model.prompts.tokens, earlier.tokens)
            assert _same_outputs(random_model.infer(*pair, size=SIZE), with_earlier)
    finally:
        random_model.clear_prompts()


def test_an_interrupted_reconstruct_with_ttt_leaves_the_prompts_as_before(random_model,
                                                                           synth_views):
    kw = dict(size=SIZE, niter=5, ttt=True, ttt_epochs=1, max_triplets=4, prompt_length=2,
              ttt_lr=1e-2, ttt_accum=1)
    try:
        # During the tuning, and after it (the prompts are tuned, the alignment is interrupted).
        for stage, at in (("ttt", 3), ("inference", 1), ("alignment", 2)):
            with pytest.raises(KeyboardInterrupt):
                test3r.reconstruct(random_model, synth_views, progress=_raise_at(stage, at), **kw)
            assert random_model.prompts is None, stage
        earlier = random_model.tune(synth_views, **{**TUNE, "prompt_length": 3})
        with pytest.raises(KeyboardInterrupt):
            test3r.reconstruct(random_model, synth_views, progress=_raise_at("alignment", 2), **kw)
        assert np.array_equal(random_model.prompts.tokens, earlier.tokens)
        # A whole call keeps its tuned prompts.
        scene = test3r.reconstruct(random_model, synth_views, **kw)
        assert scene.ttt_consistency is not None and random_model.prompts.length == 2
    finally:
        random_model.clear_prompts()


def test_infer_during_a_tune_in_another_thread_waits_for_the_tuned_prompts(random_model,
                                                                         synth_views):
    """One Model, tune in a thread, infer in the main thread while it tunes: infer waits for the
    tuning to end and returns the output with the tuned prompts (it read the prompts being tuned
    and gave a different wrong answer each time)."""
    pair = (synth_views[0], synth_views[1])
    plain = random_model.infer(*pair, size=SIZE)
    started = threading.Event()
    callbacks = []

    def progress(stage, done, total, loss):
        started.set()
        time.sleep(0.3)  # the tuning lasts >= 1.2 s: the main thread's infer starts inside it
        callbacks.append(time.perf_counter())

    tuned = {}
    worker = threading.Thread(
        target=lambda: tuned.update(prompts=random_model.tune(synth_views, progress=progress,
                                                              **TUNE)))
    try:
        worker.start()
        assert started.wait(300)
        infer_started = time.perf_counter()
        during = random_model.infer(*pair, size=SIZE)
        infer_returned = time.perf_counter()
        worker.join()
        assert len(callbacks) == tuned["prompts"].num_triplets == 4
        assert infer_started < callbacks[-1] < infer_returned
        assert np.array_equal(random_model.prompts.tokens, tuned["prompts"].tokens)
        assert _same_outputs(during, random_model.infer(*pair, size=SIZE))
        assert not _same_outputs(during, plain)
    finally:
        worker.join()
        random_model.clear_prompts()


def test_a_call_on_the_model_from_its_own_tune_callback_is_an_error(random_model, samples):
    def infer_inside(stage, done, total, loss):
        random_model.infer(samples[0], samples[1], size=SIZE)

    with pytest.raises(test3r.Error,
                       match=r"^Model.infer cannot run inside Model.tune on the same Model"):
        random_model.tune(samples, progress=infer_inside, **TUNE)
    assert random_model.prompts is None
    # A read inside a read is fine: the prompts from a plain reconstruct's callback.
    seen = []
    test3r.reconstruct(random_model, samples, size=SIZE, niter=2,
                       progress=lambda *a: seen.append(random_model.prompts))
    assert seen and all(p is None for p in seen)


def test_two_images_write_a_final_loss_of_zero(random_model, samples, tmp_path):
    """The pair viewer optimises nothing: its loss is 0 (scene.npz held NaN)."""
    run_cli("reconstruct", "--random-init", RANDOM_CONFIG, "--dtype", "fp32", "--threads", 1,
            "--size", SIZE, "--no-viewer", *samples, "--out", tmp_path / "cli")
    assert np.load(tmp_path / "cli" / "scene.npz")["final_loss"].tolist() == [0.0]
    scene = test3r.reconstruct(random_model, samples, size=SIZE)
    assert scene.used_pair_viewer and scene.final_loss == 0.0 and scene.loss_curve == []
    scene.export(tmp_path / "py", viewer=False)
    assert np.load(tmp_path / "py" / "scene.npz")["final_loss"].tolist() == [0.0]


def test_ctrl_c_stops_an_infer_that_waits_for_a_tune(synth_views):
    """A real SIGINT while the main thread's infer waits for another thread's tune raises
    KeyboardInterrupt there; the tune, stopped later by its callback, restores the prompts."""
    script = f"""
import os, signal, threading, time, test3r
# A shell that starts a job in the background (e.g. `nohup ... &`) hands it SIGINT ignored, and
# Python then installs no handler: the test is about the module, so take Python's default back.
signal.signal(signal.SIGINT, signal.default_int_handler)
model = test3r.Model(random_init={str(RANDOM_CONFIG)!r}, dtype="fp32", threads=1)
views = {[str(p) for p in synth_views]!r}
started, stop = threading.Event(), threading.Event()
def progress(*args):
    started.set()
    if stop.is_set():
        raise RuntimeError("stopped")
    time.sleep(0.05)
def work():
    try:
        model.tune(views, epochs=10000, prompt_length=2, size={SIZE}, progress=progress)
    except RuntimeError:
        pass
worker = threading.Thread(target=work)
worker.start()
started.wait()
threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
start = time.perf_counter()
try:
    model.infer(views[0], views[1], size={SIZE})
except KeyboardInterrupt:
    print(f"interrupted after {{time.perf_counter() - start:.1f}} s")
stop.set()
worker.join()
print("prompts after the stopped tune:", model.prompts)
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "interrupted after" in r.stdout, r.stdout + r.stderr
    assert "prompts after the stopped tune: None" in r.stdout, r.stdout
    print(r.stdout.strip())


def _threads_in_a_process(env_threads, script):
    """Runs `script` (which prints) in a fresh interpreter whose OMP_NUM_THREADS and
    OPENBLAS_NUM_THREADS are env_threads."""
    env = {**os.environ, "OMP_NUM_THREADS": str(env_threads),
           "OPENBLAS_NUM_THREADS": str(env_threads)}
    r = subprocess.run([sys.executable, "-c", "import test3r\n" + script], capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_threads_none_follows_the_environment_and_n_fixes_it():
    """threads=None takes OMP_NUM_THREADS, as PyTorch; threads=N sets N whatever the environment
    says; a later Model with None goes back to the environment's."""
    script = f"""
config = {str(RANDOM_CONFIG)!r}
print(test3r.Model(random_init=config, dtype="fp32").threads)
print(test3r.Model(random_init=config, dtype="fp32", threads=1).threads)
print(test3r.Model(random_init=config, dtype="fp32", threads=None).threads)
"""
    assert _threads_in_a_process(1, script) == ["1", "1", "1"]
    assert _threads_in_a_process(2, script) == ["2", "1", "2"]
    assert _threads_in_a_process(3, script) == ["3", "1", "3"]


def test_the_same_threads_give_the_same_bits_whatever_the_environment(samples):
    """threads=1 fixes the BLAS's pool too: OPENBLAS_NUM_THREADS=2 changes no bit."""
    script = f"""
import hashlib
m = test3r.Model(random_init={str(RANDOM_CONFIG)!r}, dtype="fp32", threads=1)
out = m.infer({str(samples[0])!r}, {str(samples[1])!r}, size=224)
print(hashlib.sha256(b"".join(out[k].tobytes() for k in sorted(out))).hexdigest())
"""
    assert _threads_in_a_process(1, script) == _threads_in_a_process(2, script)


@pytest.mark.skipif("TEST3R_INSTALLED_PREFIX" not in os.environ,
                    reason="run against the build tree, not a pip-installed package")
def test_the_installed_package_carries_its_stub_and_model():
    """scripts/test.sh sets TEST3R_INSTALLED_PREFIX to the virtual environment it installed the
    package into: the module imported is that one, the stub is beside it, and Model() loads the
    model installed with it."""
    prefix = pathlib.Path(os.environ["TEST3R_INSTALLED_PREFIX"]).resolve()
    module = pathlib.Path(test3r.__file__).resolve()
    assert prefix in module.parents, module
    stub = (ROOT / "python" / "test3r.pyi").read_text()
    assert (module.parent / "test3r.pyi").read_text() == stub
    installed = prefix / "share" / "test3r" / "models" / "test3r_small"
    weights = (BUNDLED / "model.safetensors").read_bytes()
    assert (installed / "model.safetensors").read_bytes() == weights
    assert test3r.Model(dtype="fp32", threads=1).config == test3r.Model(
        weights=installed, dtype="fp32", threads=1).config
