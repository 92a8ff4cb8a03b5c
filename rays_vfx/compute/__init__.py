"""How the work runs on this machine: compiled passes (:mod:`.passes`; built ahead of time by :mod:`.native`, else
compiled by numba through :mod:`.jit`, started early by :mod:`.precompile`), the cores shared among them
(:mod:`.threads`), the heap (:mod:`.memory`), caches bounded by bytes (:mod:`.cache`) and FFT sizes (:mod:`.fft`).
Importing this package imports none of them."""
