"""The suite's own turns among pytest-xdist workers (``conftest.FileTurns``): an ``alone`` test
waits for the file running on another worker to end and holds off the files that would start
while it runs. Each ``FileTurns`` opens the locks anew, so threads stand in for workers (flock
locks belong to the open file, not the process)."""

import fcntl
import threading
import time

from conftest import FileTurns


def _gate_is_held() -> bool:
    with open(FileTurns.path("gate"), "a") as probe:
        try:
            fcntl.flock(probe, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(probe, fcntl.LOCK_UN)
        return False


def test_an_alone_test_waits_for_the_running_file_and_holds_off_new_ones(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXPLAN_TEST_SESSION_CACHE", str(tmp_path))
    events, record = [], threading.Lock()

    def log(event):
        with record:
            events.append(event)

    running, alone, later = FileTurns(), FileTurns(), FileTurns()

    def run_alone():
        alone.begin("test_b.py", alone=True)
        log("b alone")
        log("b ends")
        alone.end("test_b.py", None)

    def run_later():
        later.begin("test_c.py", alone=False)
        log("c runs")
        later.end("test_c.py", None)

    running.begin("test_a.py", alone=False)
    log("a runs")
    threads = [threading.Thread(target=run_alone), threading.Thread(target=run_later)]
    threads[0].start()
    deadline = time.monotonic() + 10.0
    while not _gate_is_held():  # the alone test has taken the gate
        assert time.monotonic() < deadline, "the alone test never took the gate"
        time.sleep(0.01)
    threads[1].start()
    time.sleep(0.2)  # time for either to run, were it let through
    log("a ends")
    running.end("test_a.py", "test_d.py")
    for thread in threads:
        thread.join(10.0)
        assert not thread.is_alive()
    assert events == ["a runs", "a ends", "b alone", "b ends", "c runs"]
    for turns in (running, alone, later):
        turns.close()
