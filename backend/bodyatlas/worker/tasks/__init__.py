"""Celery tasks, one module per stage. Each loads its inputs from the store, calls the core, stores the results.

Per body, a chain of immutable signatures (one Job tracks it):

    scans: fit -> measure -> spectrum          rows: synthesise -> measure -> spectrum

`fit`, `synthesise` and `spectrum` go to the `heavy` queue, `measure` to `light` (by the
task names' `bodyatlas.heavy.` / `bodyatlas.light.` prefix, `worker/app.py`). Every stage
is idempotent: it returns at once when its output is already stored (a task redelivered
after its worker died finds the work done, or redoes only that stage). Every task derives
from `base.BodyAtlasTask`: transient failures are retried with backoff and jitter; any
other error ends the body (or analysis) and its job in FAILURE with the error kept, and
the stage returns normally so a chord over a dataset still completes. Per-dataset work
(analysis) runs once no body of the dataset is unfinished: as the callback of a chord
over the bodies' chains, or, when queued on its own, by re-checking every few seconds
until they are. The core modules are plain imports: a missing one fails when the worker
starts, not in a job.

    base.py       the base task, run_stage (a body's stage), run_dataset_job (a job over a dataset), in_flight
    fitting.py    fit, synthesise (batched), enrich, the demo body: the tasks that make a mesh
    measuring.py  measure
    spectra.py    spectrum (one solver per worker process)
    analysis.py   the per-dataset analysis
    sizing.py     chart optimisation, the coverage-sizes curve, the fit model of each size
"""

from bodyatlas.worker.tasks.base import (BodyAtlasTask, DeliveriesExhausted, in_flight, public_error,  # noqa: F401
                                         run_dataset_job, run_stage)
from bodyatlas.worker.tasks.fitting import (_fit, _synthesise, enrich_body, fit_body,  # noqa: F401
                                            generate_demo_body, synthesise_body)
from bodyatlas.worker.tasks.measuring import _measure, measure_body  # noqa: F401
from bodyatlas.worker.tasks.spectra import _SPECTRUM_SOLVERS, _spectrum, spectrum_body, spectrum_of  # noqa: F401
from bodyatlas.worker.tasks.analysis import run_analysis  # noqa: F401
from bodyatlas.worker.tasks.sizing import fit_models, optimize_chart, size_curve  # noqa: F401
from bodyatlas.worker.context import store_mesh  # noqa: F401
