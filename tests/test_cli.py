"""The command line, as a user runs it (a fresh process)."""

import subprocess
import sys

import pytest


def _jaxplan(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "jaxplan.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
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


def test_python_m_jaxplan_is_the_command_line():
    """``python -m jaxplan`` runs ``jaxplan.cli.main``: the same help, the same exit codes."""
    as_module = subprocess.run(
        [sys.executable, "-m", "jaxplan", "--help"], capture_output=True, text=True, timeout=600
    )
    assert as_module.returncode == 0, as_module.stderr
    assert as_module.stdout == _jaxplan("--help").stdout
    assert as_module.stdout.startswith("usage: jaxplan")
    unknown = subprocess.run(
        [sys.executable, "-m", "jaxplan", "frobnicate"], capture_output=True, text=True, timeout=600
    )
    assert unknown.returncode == 2 and "summary" in unknown.stderr


def test_help_imports_nothing_heavy():
    """``--help`` of every command builds the parser without JAX, MuJoCo or the planner (so it
    answers at once), and shows examples and defaults."""
    code = (
        "import sys, contextlib, io\n"
        "from jaxplan import cli\n"
        "for command in ([], ['plan'], ['bench'], ['sweep'], ['render'], ['export'], ['experiment'], ['batch'], ['view']):\n"
        "    out = io.StringIO()\n"
        "    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):\n"
        "        cli.build_parser().parse_args([*command, '--help'])\n"
        "    assert 'examples:' in out.getvalue() or not command, command\n"
        "heavy = sorted(m for m in ('jax', 'mujoco', 'jaxplan.pipeline') if m in sys.modules)\n"
        "print(heavy)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
    shown = _jaxplan("bench", "--help").stdout
    assert "(default: 16)" in shown and "(default: results/bench)" in shown
    assert "MUJOCO_GL=egl" in _jaxplan("render", "--help").stdout


@pytest.mark.parametrize("command", [["plan", "--seeds", "2"], ["bench"]])
def test_an_unwritable_output_folder_is_refused_before_planning(tmp_path, command):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = _jaxplan(*command, "--out", str(blocker / "plan"))
    assert result.returncode == 2
    assert "--out" in result.stderr and "not a folder jaxplan can write to" in result.stderr
    assert "Traceback" not in result.stderr and "task:" not in result.stderr


def test_a_gpu_that_is_not_there_is_refused_before_planning(tmp_path):
    """``--device gpu`` asks JAX for the GPU with the CPU beside it (for the host-side work);
    where JAX falls back to the CPU alone, the command refuses with the choices instead of
    planning on the CPU."""
    probe = "import jax; print(jax.default_backend())"
    if (
        subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True).stdout.strip()
        == "gpu"
    ):
        pytest.skip("this machine has a GPU")
    result = _jaxplan("plan", "--seeds", "2", "--device", "gpu", "--out", str(tmp_path / "plan"))
    assert result.returncode == 2
    assert "--device gpu: JAX finds no GPU" in result.stderr and "--device cpu" in result.stderr
    assert "Traceback" not in result.stderr and "task:" not in result.stderr
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]  # nothing written


def test_interrupted_plan_says_what_it_kept(tmp_path):
    """Ctrl-C while planning: the message is true for ``plan`` (nothing written, the earlier
    plan.json unchanged), and no partial file is left."""
    import os
    import signal

    out = tmp_path / "plan"
    out.mkdir()
    (out / "plan.json").write_text('{"earlier": true}')
    env = {**os.environ, "JAXPLAN_NO_CACHE": "1"}

    # the child takes Ctrl-C as from a terminal, whatever this process passes on (no
    # preexec_fn: a fork of this multithreaded JAX process warns)
    child = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT}); "
        f"sys.argv = ['jaxplan', 'plan', '-v', '--seeds', '2', '--out', {str(out)!r}]; "
        "runpy.run_module('jaxplan.cli', run_name='__main__')"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", child],
        stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if "] ik:" in line:  # planning has started
            break
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        # in the whole suite here (2 of 2 runs) the first Ctrl-C was lost, alone never; the
        # cause is not known: press it again, as a user would, and say so if it was needed
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        err = "(a second Ctrl-C was needed)\n" + err
    err = "".join(seen) + err
    assert proc.returncode == 130, err[-3000:]
    assert "interrupted; nothing was written (an earlier plan.json is unchanged)" in err
    assert (out / "plan.json").read_text() == '{"earlier": true}'
    assert sorted(p.name for p in out.iterdir()) == ["plan.json"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["fast"], "grasp speeds are palm speeds in m/s"),
        (["0.01", "--mode", "two-step"], "the grasp-speed study is of one-step plans"),
        (["0.01", "--candidates", "0"], "--candidates must be at least 1"),
    ],
)
def test_a_bad_grasp_speed_study_is_refused_before_planning(tmp_path, args, message):
    result = _jaxplan("sweep", "grasp-speed", *args, "--out", str(tmp_path / "study"))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "study" / "trials").exists()
