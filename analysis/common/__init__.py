"""What every experiment of :mod:`analysis` shares and none owns: the worker pools
(:mod:`~analysis.common.executors`), the disk cache of computed results
(:mod:`~analysis.common.result_cache`), plain-text tables (:mod:`~analysis.common.tables`) and a
description of the machine behind a measured time (:mod:`~analysis.common.machine`). It imports
nothing else of :mod:`analysis`."""
