"""``python -m agents.search ...``: the CMA-ES search's command line (:func:`agents.search.cmaes.main`)."""

from .cmaes import main

if __name__ == "__main__":
    raise SystemExit(main())
