"""Build of the one compiled module, faceedit.render._kernels (the renderer's inner loops; plain C
over the buffer protocol, only Python's headers needed).  Everything else is in pyproject.toml.
The extension is optional: where no C compiler is found the install still succeeds and the
renderer uses its numpy code (the same results, slower; `faceedit.render.kernels.AVAILABLE`)."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("faceedit.render._kernels", ["faceedit/render/_kernels.c"],
                             extra_compile_args=["-O3", "-ffp-contract=off", "-fno-math-errno"],
                             optional=True)])
