"""Where a photo opened in a running editor spends its time (issue 13's second-photo target):
a timeline of every background Task (queued -> ran -> its done callback, thread CPU), per photo.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" \\
        .venv/bin/python benchmarks/bench_second_photo.py [--idle-s 0] PHOTO [PHOTO ...]

The editor starts on the demo photo (as ``bench_startup.py``'s editor child); each PHOTO is then
opened and timed to ``controller.settled``; ``--idle-s`` waits that long after each (0: the next
opens at once, as the start-up benchmark's second photo, while the docks may still be computing the
previous one).  Times in ms from the open; tasks that end after the photo settled are not listed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

T0 = time.perf_counter()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("photos", nargs="+", type=Path)
    ap.add_argument("--idle-s", type=float, default=0.0, help="wait this long (event loop running) after each photo")
    args = ap.parse_args(argv)
    import faceedit.gui.workers as W

    events: list = []
    orig_run, orig_start = W.Task.run, W.TaskRunner.start

    def run(self):  # worker thread
        t, c = time.perf_counter(), time.thread_time()
        try:
            orig_run(self)
        finally:
            events.append((self.name, "run", t, time.perf_counter(), (time.thread_time() - c) * 1000))

    def start(self, task, on_done, on_failed, on_progress=None):
        queued = time.perf_counter()

        def done(result, name=task.name):
            on_done(result)
            events.append((name, "queued->done", queued, time.perf_counter(), 0.0))

        return orig_start(self, task, done, on_failed, on_progress)

    W.Task.run, W.TaskRunner.start = run, start
    from faceedit.gui.app import create_window, demo_path, make_app

    app = make_app()
    win = create_window()
    win.show()
    app.processEvents()
    win.dialogs.responder = lambda *a: True

    def idle(seconds):
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            app.processEvents()
            time.sleep(0.005)

    win.open_path(demo_path())
    win.controller.wait_settled(120)
    while not getattr(win.mesh_view, "built", True):
        app.processEvents()
        time.sleep(0.002)
    idle(args.idle_s)
    for photo in args.photos:
        events.clear()
        t, cpu = time.perf_counter(), time.process_time()
        if not win.open_path(photo) or not win.controller.wait_settled(120):
            raise SystemExit(f"{photo}: not opened and settled")
        print(f"{photo.name}: settled {1000 * (time.perf_counter() - t):.0f} ms, "
              f"process CPU {1000 * (time.process_time() - cpu):.0f} ms (all threads)")
        for name, kind, a, b, c in sorted(events, key=lambda e: e[2]):
            print(f"  {name:22s} {kind:13s} {1000 * (a - t):7.0f} -> {1000 * (b - t):7.0f} ms  thread CPU {c:5.0f} ms")
        idle(args.idle_s)
    win.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
