"""The suite's own turns among pytest-xdist workers (``conftest.FileTurns``): an ``alone`` test
waits for the file running on another worker to end and holds off the files that would start
while it runs; the session's first files run before any other. Each ``FileTurns`` opens the
locks anew, so threads stand in for workers (flock locks belong to the open file, not the
process)."""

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


def test_the_first_files_run_before_any_other_file_in_their_order(tmp_path, monkeypatch):
    """Two first files on two workers, one after the other in their order (both alone; the
    second begun first), and a third worker's file, begun before either, after both."""
    monkeypatch.setenv("JAXPLAN_TEST_SESSION_CACHE", str(tmp_path))
    events, record = [], threading.Lock()

    def log(event):
        with record:
            events.append(event)

    first = ("test_z.py", "test_y.py")
    other, one, two = (FileTurns(first) for _ in range(3))

    def run(turns, name, alone):
        turns.begin(name, alone=alone, name=name)
        log(f"{name} starts")
        time.sleep(0.1)
        log(f"{name} ends")
        turns.end(name, None, name=name)

    threads = [threading.Thread(target=run, args=(other, "test_a.py", False))]
    threads[0].start()  # the other worker is first to begin
    time.sleep(0.2)  # time for its file to run, were it let through
    threads += [
        threading.Thread(target=run, args=(t, n, True))
        for t, n in ((one, "test_y.py"), (two, "test_z.py"))
    ]
    threads[1].start()  # the second first file begins before the first one
    time.sleep(0.2)  # time for it to run, were it let through
    threads[2].start()
    for thread in threads:
        thread.join(10.0)
        assert not thread.is_alive()
    assert events == [
        "test_z.py starts", "test_z.py ends", "test_y.py starts", "test_y.py ends",
        "test_a.py starts", "test_a.py ends",
    ]  # fmt: skip
    for turns in (other, one, two):
        turns.close()
