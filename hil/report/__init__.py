"""The report of ``python -m hil run``: ``results.json``, ``report.md`` with its figures (PNG), and the
CAN log as candump ``.log`` and Vector ``.asc``. The report only reads results: the chapter-5 job
runs beside the session (:mod:`hil.chapter5_session`, which gathers what only the rig knows, its
true Θ and its hard-stop contacts, beside what the master found).

* :mod:`hil.report.results`: the ``results.json`` document;
* :mod:`hil.report.figures`: the figures (Figs 5.5 to 5.11 of the thesis, and the IJ search);
* :mod:`hil.report.markdown`: ``report.md``, every statement of a result computed from the results;
* :mod:`hil.report.status`: the one-line progress display;
* :mod:`hil.report.thesis`: the thesis's values (Tables 5.3, 5.4, 5.6) the report compares with.
"""
