"""`pipeline relabel` with its driver SIGKILLed mid-run, while it saves the manifest entry of
its first finished shard: a re-run ends with the undisturbed run's dataset (the same checksums)."""

from __future__ import annotations

import json

import pytest

from mapf.faults import ENV_VAR
from mapf.io_util import TMP_MARK
from pipeline_helpers import kill_session, run_main, shard_contents, start_cli
from storage.manifest import MANIFEST_NAME
from test_pipeline_relabel import RUN, checkpoint  # noqa: F401 (a fixture)

pytestmark = pytest.mark.heavy


def test_a_relabel_run_killed_mid_run_resumes_to_the_undisturbed_dataset(checkpoint, tmp_path, local_ray):  # noqa: F811
    args = ["relabel", "--checkpoint", str(checkpoint), *RUN]
    undisturbed = tmp_path / "undisturbed"
    assert run_main([*args, "--out", str(undisturbed)]) == 0

    out = tmp_path / "relabelled"
    log = tmp_path / "killed.log"
    # Save 1 creates the manifest, save 2 would add the first finished shard.
    process = start_cli([*args, "--out", str(out)], log, env={ENV_VAR: f"replace:{MANIFEST_NAME}#2=kill"})
    try:
        assert process.wait(timeout=300) < 0, log.read_text()[-3000:]
    finally:
        kill_session(process.pid)
    assert json.loads((out / MANIFEST_NAME).read_text())["shards"] == []
    assert list(out.glob(f".{MANIFEST_NAME}{TMP_MARK}*")), "it died with the new manifest unrenamed"

    assert run_main([*args, "--out", str(out)]) == 0
    assert shard_contents(out) == shard_contents(undisturbed)
