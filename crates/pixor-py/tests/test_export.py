"""`pixor.export` against `pixor export`: the same file, byte for byte, and a model the
detector loads; the builder's refusals as the binary words them."""

import subprocess

import pytest

import pixor
from conftest import ROOT, SAMPLE

TINY = ROOT / "tests" / "golden" / "pixor-tiny.toml"


@pytest.mark.parametrize("fold_bn", [False, True])
def test_export_writes_what_pixor_export_writes(tmp_path, pixor_bin, fold_bn):
    ours, theirs = tmp_path / "py.onnx", tmp_path / "cli.onnx"
    report = pixor.export(TINY, ours, seed=7, fold_bn=fold_bn)
    command = [str(pixor_bin), "export", "--config", str(TINY), "--out", str(theirs), "--seed", "7"]
    subprocess.run(command + (["--fold-bn"] if fold_bn else []), check=True, capture_output=True)
    assert ours.read_bytes() == theirs.read_bytes()
    assert report["path"] == str(ours) and report["profile"] == "pixor-tiny"
    assert report["input_shape"][0] == 1 and report["parameters"] > 0 and report["macs"] > 0
    assert (report["batch_norms_folded"] > 0) == fold_bn
    detector = pixor.Detector(ours)
    assert detector.config["profile"] == "pixor-tiny"
    assert detector.config["input_shape"] == report["input_shape"]
    detector.detect_file(SAMPLE)


@pytest.mark.parametrize("stages", [["--with-preprocess"], ["--with-decode"], ["--with-preprocess", "--with-decode"]])
def test_self_contained_exports_are_pixor_exports_and_detect_alike(tmp_path, pixor_bin, stages):
    plain, ours, theirs = tmp_path / "plain.onnx", tmp_path / "py.onnx", tmp_path / "cli.onnx"
    pixor.export(TINY, plain, seed=7)
    flags = {"with_preprocess": "--with-preprocess" in stages, "with_decode": "--with-decode" in stages}
    pixor.export(TINY, ours, seed=7, **flags)
    command = [str(pixor_bin), "export", "--config", str(TINY), "--out", str(theirs), "--seed", "7"]
    subprocess.run(command + stages, check=True, capture_output=True)
    assert ours.read_bytes() == theirs.read_bytes() != plain.read_bytes()
    # The runtime takes the network back out: the same boxes as the plain export's.
    expected = pixor.Detector(plain, score_threshold=0.0).detect_file(SAMPLE)
    got = pixor.Detector(ours, score_threshold=0.0).detect_file(SAMPLE)
    assert got.tobytes() == expected.tobytes() and len(got) > 0


def test_seeds_give_different_models(tmp_path):
    pixor.export(str(TINY), str(tmp_path / "a.onnx"), seed=1)
    pixor.export(TINY, tmp_path / "b.onnx", seed=2)
    assert (tmp_path / "a.onnx").read_bytes() != (tmp_path / "b.onnx").read_bytes()


def test_the_paper_profile_exports(tmp_path):
    report = pixor.export(ROOT / "models" / "pixor-sim.toml", tmp_path / "sim.onnx")
    assert report["profile"] == "pixor-sim"
    assert pixor.Detector(tmp_path / "sim.onnx", threads=2).config["profile"] == "pixor-sim"


def test_refusals_are_the_lines_pixor_prints(tmp_path, cli):
    out = str(tmp_path / "m.onnx")
    missing = tmp_path / "missing.toml"
    with pytest.raises(OSError) as raised:
        pixor.export(missing, out)
    assert str(raised.value) == cli.error_line("export", "--config", str(missing), "--out", out)
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.read_text().replace('cell_anchor = "center"', 'cell_anchor = "middle"'))
    with pytest.raises(pixor.ExportError) as raised:
        pixor.export(bad, out)
    assert str(raised.value).startswith(f"{bad}: invalid profile")
    assert str(raised.value) == cli.error_line("export", "--config", str(bad), "--out", out)
    weights = tmp_path / "w.safetensors"
    weights.write_bytes(b"not safetensors")
    with pytest.raises(pixor.ExportError) as raised:
        pixor.export(TINY, out, weights=weights)
    assert str(raised.value) == cli.error_line(
        "export", "--config", str(TINY), "--out", out, "--weights", str(weights)
    )
    with pytest.raises(OSError, match="no-such-dir"):
        pixor.export(TINY, tmp_path / "no-such-dir" / "m.onnx")
