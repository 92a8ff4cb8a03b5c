import threading

import pytest

from rays_vfx.pipeline.writer import BackgroundWriter


def test_writes_run_in_order_one_at_a_time_off_the_calling_thread():
    done, threads, in_flight = [], set(), []
    lock = threading.Lock()

    def write(k):
        with lock:
            in_flight.append(k)
            assert len(in_flight) == 1
        threads.add(threading.current_thread().name)
        done.append(k)
        with lock:
            in_flight.remove(k)

    with BackgroundWriter() as writer:
        for k in range(5):
            writer.submit(lambda k=k: write(k))
    assert done == list(range(5))
    assert threads and threading.current_thread().name not in threads


def test_a_failed_write_is_raised_before_the_next_write_starts():
    started = []

    def fail():
        raise OSError("out.0001.exr: write failed")

    with pytest.raises(OSError, match="out.0001.exr"):
        with BackgroundWriter() as writer:
            writer.submit(fail)
            writer.submit(lambda: started.append(2))
    assert started == []


def test_the_last_write_is_waited_for_and_its_error_raised_on_exit():
    with pytest.raises(OSError, match="last"):
        with BackgroundWriter() as writer:
            writer.submit(lambda: (_ for _ in ()).throw(OSError("last")))


def test_a_write_that_fails_part_way_leaves_neither_the_file_nor_its_temporary(tmp_path):
    from rays_vfx.errors import OutputError
    from rays_vfx.io.paths import atomic_output

    target = tmp_path / "out.0001.exr"
    with pytest.raises(OutputError, match="out.0001.exr: write failed: disk full"):
        with atomic_output(target) as tmp:
            tmp.write_bytes(b"half a frame")
            raise OSError(28, "disk full")
    assert list(tmp_path.iterdir()) == []
