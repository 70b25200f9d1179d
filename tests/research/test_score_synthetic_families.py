"""research/scripts/score_synthetic_families.py: the mixed recipe's validation sets and their command line."""
import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "research" / "scripts" / "score_synthetic_families.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_unknown_set_is_one_line_error():
    done = _run("--method", "sgbm", "--sets", "default,forest")
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and "unknown set 'forest'" in lines[-1], done.stderr
    assert "Traceback" not in done.stderr


def test_the_stages_are_refused_with_another_method_and_the_removed_modes_everywhere():
    for stage in (["--refine", "lr"], ["--pipeline"], ["--fuse", "off"]):
        done = _run("--method", "sgbm", "--sets", "room", *stage)
        assert done.returncode == 2 and "apply to the network" in done.stderr.strip().splitlines()[-1]
    for removed in (["--refine", "on"], ["--fuse", "hybrid"], ["--fuse", "sgbm"]):
        done = _run("--weights", "synthetic", "--sets", "room", *removed)
        assert done.returncode == 2 and "invalid choice" in done.stderr.strip().splitlines()[-1]


def test_weights_or_method_is_required():
    done = _run("--sets", "room")
    assert done.returncode == 2 and "one of the arguments --weights --method is required" in done.stderr


def test_motorcycle_root_that_cannot_be_written_is_one_line_error_from_any_directory(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    done = subprocess.run([sys.executable, str(SCRIPT), "--method", "sgbm", "--sets", "motorcycle",
                           "--motorcycle-root", str(blocker / "motorcycle")],
                          capture_output=True, text=True, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert lines[0].startswith("error: could not write the Motorcycle pair into")


def test_each_set_runs_at_its_scale_and_the_larger_sets_are_what_they_say(load_script, monkeypatch, tmp_path,
                                                                          capsys):
    score = load_script("score_synthetic_families")
    calls = {}

    def fake_eval(args):
        name = next(a.split("=", 1)[1] for a in args if a.startswith("seed="))
        calls[name] = args
        return {"method": "lightstereo_s (w.safetensors); " + ("pipeline" if "--pipeline" in args else "network"),
                "regions": {"all": {"pooled": {"d1": 1.0, "epe": 1.0}, "per_image_mean": {"bad2": 2.0, "bad3": 3.0,
                                                                                            "epe": 4.0}}}}

    monkeypatch.setattr(score, "run_eval", fake_eval)
    out = tmp_path / "fig.json"
    assert score.main(["--weights", "w.safetensors", "--sets", "room_32,room_vga,clutter_18",
                       "--synthetic-scale", "1", "--json", str(out)]) == 0

    def opt(args, key):
        return args[args.index(key) + 1]

    room32, vga, clutter18 = calls["2800042"], calls["2800044"], calls["2800043"]
    assert opt(room32, "--scale") == "1" and opt(clutter18, "--scale") == "1"
    assert opt(vga, "--scale") == "auto"  # a camera's frames, as a user runs them
    assert "height=480" in vga and "width=640" in vga and "layout=room" in vga
    assert opt(room32, "--max-samples") == "32" and "num_samples=32" in room32 and "height=256" in room32
    assert opt(clutter18, "--max-samples") == "18" and "num_objects=[40, 90]" in clutter18
    record = json.loads(out.read_text())
    assert record["figures"] == {"room_32": 2.0, "room_vga": 2.0, "clutter_18": 3.0}
    assert record["reported"] == {"room_32_epe": 4.0, "room_vga_epe": 4.0, "clutter_18_epe": 4.0}  # every EPE
    # eval's label of what it ran, printed once per pipeline and written per set
    label = "lightstereo_s (w.safetensors); network"
    assert record["methods"] == dict.fromkeys(("room_32", "room_vga", "clutter_18"), label)
    assert capsys.readouterr().out.count(f"method: {label}\n") == 1
    # The stages' rules: the network alone, every stage given to eval explicitly.
    assert "--pipeline" not in room32 and record["pipeline"] == "network"
    for key, value in (("--rows", "off"), ("--refine", "off"), ("--denoise", "off"), ("--fuse", "off")):
        assert opt(room32, key) == value and record[key[2:]] == value
    calls.clear()
    assert score.main(["--weights", "w.safetensors", "--sets", "room_vga", "--refine", "lr"]) == 0
    assert opt(calls["2800044"], "--refine") == "lr" and opt(calls["2800044"], "--fuse") == "off"
    calls.clear()  # as predict runs it: eval --pipeline, its stages explicit, the synthetic sets at auto
    assert score.main(["--weights", "w.safetensors", "--sets", "room_32,room_vga", "--pipeline", "--fuse", "off",
                       "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    for args in calls.values():
        assert "--pipeline" in args and opt(args, "--scale") == "auto"
        assert [opt(args, k) for k in ("--rows", "--refine", "--denoise", "--fuse")] == ["fix", "lr", "auto", "off"]
    assert record["pipeline"] == "default" and record["synthetic_scale"] == "auto"
    assert (record["rows"], record["refine"], record["denoise"], record["fuse"]) == ("fix", "lr", "auto", "off")
    calls.clear()
    assert score.main(["--weights", "w.safetensors", "--sets", "room_32", "--pipeline", "--synthetic-scale", "1"]) == 0
    assert opt(calls["2800042"], "--scale") == "1" and opt(calls["2800042"], "--fuse") == "auto"
    calls.clear()  # the model card's scale-1 cells of the rooms: --fixed-scale moves them, and only them
    assert score.main(["--weights", "w.safetensors", "--sets", "room_32,room_vga", "--synthetic-scale", "auto",
                       "--fixed-scale", "1", "--json", str(out)]) == 0
    assert opt(calls["2800044"], "--scale") == "1" and opt(calls["2800042"], "--scale") == "auto"
    assert json.loads(out.read_text())["fixed_scale"] == "1"
    calls.clear()  # the card's auto column: the accurate preset's scaling, every other stage off
    assert score.main(["--weights", "w.safetensors", "--sets", "room_vga", "--preset", "accurate", "--rows", "off",
                       "--denoise", "off", "--refine", "off", "--fuse", "off", "--json", str(out)]) == 0
    assert opt(calls["2800044"], "--preset") == "accurate" and opt(calls["2800044"], "--fuse") == "off"
    assert json.loads(out.read_text())["pipeline"] == "accurate"
    calls.clear()  # with the preset alone, its stages are given to eval as the preset has them
    assert score.main(["--weights", "w.safetensors", "--sets", "room_vga", "--preset", "accurate"]) == 0
    assert [opt(calls["2800044"], k) for k in ("--rows", "--refine", "--denoise", "--fuse")] == ["fix", "lr", "auto",
                                                                                               "auto"]
    calls.clear()  # fresh draws (the third fusion rule's): every synthetic seed moved, nothing else
    assert score.main(["--weights", "w.safetensors", "--sets", "room_32,room_vga_n2", "--seed-offset", "300000",
                       "--fuse", "planes", "--json", str(out)]) == 0
    assert sorted(calls) == ["3100042", "3100044"]
    assert "sensor_noise=2.0" in calls["3100044"] and opt(calls["3100044"], "--fuse") == "planes"
    assert json.loads(out.read_text())["seed_offset"] == 300000


def test_the_torcs_sets_are_their_base_sets_painted_from_the_folder_on_new_seeds(load_script):
    score = load_script("score_synthetic_families")
    for name, base, seed in (("room_vga_torcs", "room_vga", "2800047"),
                             ("driving_kitti_24_torcs", "driving_kitti_24", "2800048")):
        args, base_args = score.SETS[name][0], score.SETS[base][0]
        assert f"seed={seed}" in args and not any(a.startswith("seed=28000") and a != f"seed={seed}" for a in args)
        assert [a for a in args if not a.startswith(("seed=", "photo_"))] == \
            [a for a in base_args if not a.startswith("seed=")] + ["--data-option", "--data-option"]
        folder = next(a.split("=", 1)[1] for a in args if a.startswith("photo_dir="))
        assert folder.endswith("data/textures_torcs") and "photo_share=1.0" in args
        assert score.SETS[name][1:] == score.SETS[base][1:]
    assert score.FIXED_SCALE["room_vga_torcs"] == score.FIXED_SCALE["room_vga_2"] == "auto"
    assert score.FIXED_SCALE["default_16"] == "auto"


def test_the_noisy_sets_are_their_base_frames_with_sensor_noise_at_the_base_sets_scale(load_script):
    score = load_script("score_synthetic_families")
    for name, base in (("room_vga_n2", "room_vga"), ("driving_kitti_24_n2", "driving_kitti_24")):
        args, base_args = score.SETS[name][0], score.SETS[base][0]
        assert args == [*base_args, "--data-option", "sensor_noise=2.0"]  # the same seed: the same frames
        assert score.SETS[name][1:] == score.SETS[base][1:]
        assert score.FIXED_SCALE.get(name) == score.FIXED_SCALE.get(base)
    jpeg = score.SETS["room_vga_n2_jpeg85"]
    assert jpeg[0] == [*score.SETS["room_vga_n2"][0], "--data-option", "jpeg_quality=85"]
    assert jpeg[1:] == score.SETS["room_vga_n2"][1:] and score.FIXED_SCALE["room_vga_n2_jpeg85"] == "auto"


def test_the_jpeg_sets_of_the_lower_gate_are_room_vga_through_jpeg(load_script):
    score = load_script("score_synthetic_families")
    base = score.SETS["room_vga"][0]
    q85 = ["--data-option", "jpeg_quality=85"]
    assert score.SETS["room_vga_jpeg85"][0] == [*base, *q85]
    assert score.SETS["room_vga_n1_jpeg85"][0] == [*base, "--data-option", "sensor_noise=1.0", *q85]
    for name in ("room_vga_jpeg85", "room_vga_n1_jpeg85"):
        assert score.SETS[name][1:] == ([], "bad2") and score.FIXED_SCALE[name] == "auto"
