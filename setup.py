"""Build of the compiled modules: faceedit.render._kernels (the renderer's inner loops) and
faceedit.fit._kernels (the fitter's); plain C over the buffer protocol, only Python's headers
needed.  Everything else is in pyproject.toml.  The extensions are optional: where no C compiler
is found the install still succeeds and the renderer and the fitter use their numpy code (the same
results, slower; `faceedit.render.kernels.AVAILABLE`, `faceedit.fit.kernels.AVAILABLE`)."""

from setuptools import Extension, setup

FLAGS = ["-O3", "-ffp-contract=off", "-fno-math-errno"]
COMMON = ["faceedit/_buffers.h"]  # the buffer helpers both include
setup(ext_modules=[Extension("faceedit.render._kernels", ["faceedit/render/_kernels.c"], depends=COMMON,
                             extra_compile_args=FLAGS, optional=True),
                   Extension("faceedit.fit._kernels", ["faceedit/fit/_kernels.c"], depends=COMMON,  # the fitter's (contour rounds)
                             extra_compile_args=FLAGS, optional=True)])
