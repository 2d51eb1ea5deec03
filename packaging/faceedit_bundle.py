"""The bundle's entry point (PyInstaller): the ``faceedit`` command, editor included."""

import multiprocessing

if __name__ == "__main__":
    multiprocessing.freeze_support()  # `faceedit batch` starts worker processes from the frozen executable
    from faceedit.cli import main

    raise SystemExit(main())
