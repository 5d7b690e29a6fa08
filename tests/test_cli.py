"""The command line, as a user runs it (a fresh process)."""

import subprocess
import sys

import pytest


def _jaxplan(*args):
    return subprocess.run(
        [sys.executable, "-m", "jaxplan.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_summary_on_the_default_scene():
    result = _jaxplan("summary")
    assert result.returncode == 0, result.stderr
    assert "pick object  juice_box" in result.stdout
    assert "FK check     passed" in result.stdout
    assert "Failed to import" not in result.stdout


def test_summary_on_a_missing_scene_names_the_problem():
    result = _jaxplan("summary", "--scene", "no/such/scene.xml")
    assert result.returncode == 2
    assert "scene file 'no/such/scene.xml' does not exist" in result.stderr


@pytest.mark.parametrize("args", [[], ["frobnicate"]])
def test_unknown_command_lists_the_choices(args):
    result = _jaxplan(*args)
    assert result.returncode == 2
    assert "summary" in result.stderr
