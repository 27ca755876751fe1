"""The run directory carries its label schema and model dims, and they are read back."""

from __future__ import annotations

import json
import shutil

import pytest

from gesturegen.checkpoint import RunDir
from gesturegen.config import load_config
from gesturegen.dims import ModelDims
from gesturegen.errors import UserError
from gesturegen.labels import load_schema, schema_difference


def _run_with_schema(tmp_path, schema_json: dict) -> RunDir:
    run = RunDir(tmp_path / "run")
    run.root.mkdir()
    (run.root / "labels.json").write_text(json.dumps(schema_json))
    return run


def test_schema_round_trip_is_accepted(tmp_path):
    run = _run_with_schema(tmp_path, load_schema().to_json())
    assert run.schema() is load_schema()


@pytest.mark.parametrize(
    "edit, phrase",
    [
        (lambda s: s["groups"][3]["classes"].pop(), "classes differ"),
        (lambda s: s["groups"].reverse(), "label groups"),
        (lambda s: s["occurrence"].update(rise_s=1.0), "occurrence rule"),
        (lambda s: s.update(version=99), "schema version"),
    ],
)
def test_other_schema_refuses_to_load_naming_the_difference(tmp_path, edit, phrase):
    other = load_schema().to_json()
    edit(other)
    assert schema_difference(other, load_schema().to_json()) is not None
    run = _run_with_schema(tmp_path, other)
    with pytest.raises(UserError) as info:
        run.schema()
    msg = str(info.value)
    assert "labels.json" in msg and phrase in msg and "\n" not in msg


def test_missing_schema_is_a_user_error(tmp_path):
    run = RunDir(tmp_path)
    with pytest.raises(UserError, match="labels.json"):
        run.schema()


def test_dims_round_trip_through_meta(tmp_path):
    from gesturegen.config import packaged_config_path

    cfg = load_config(packaged_config_path("tiny"))
    dims = ModelDims.from_config(cfg, audio_feature_dim=7, vocab_size=11, n_speakers=3)
    data = tmp_path / "data"
    data.mkdir()
    (data / "labels.json").write_text(json.dumps(load_schema().to_json()))
    run = RunDir(tmp_path / "run")
    run.initialise(cfg, data, dims)
    assert run.dims() == dims
    meta = json.loads((run.root / "meta.json").read_text())
    assert meta["dims"]["label_groups"] == list(load_schema().names)


@pytest.mark.xdist_group("tiny_run")
def test_generate_refuses_a_run_of_another_schema(tiny_run, tmp_path, capsys):
    """``generate`` with a run trained under another schema: exit 2, one line, no output."""
    import numpy as np
    import soundfile as sf

    from gesturegen.cli import main

    _, _, run_dir = tiny_run
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    schema = json.loads((copy / "labels.json").read_text())
    schema["groups"][0]["classes"].pop()
    (copy / "labels.json").write_text(json.dumps(schema))
    wav = tmp_path / "a.wav"
    sf.write(wav, np.zeros(16000, np.float32), 16000)
    out = tmp_path / "out.npz"
    rc = main(["generate", "--checkpoint", str(copy), "--audio", str(wav), "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1 and "another label schema" in lines[0] and "labels.json" in lines[0]
    assert not out.exists()
