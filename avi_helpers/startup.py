"""Start-up settings of the processes that read notebooks: the headless runner and the test
session (``pyproject.toml`` loads this module first, as ``-p avi_helpers.startup``).

papermill and nbval read notebooks through nbformat, which validates them with jsonschema;
jsonschema imports the optional ``rfc3987_syntax`` when it is installed (JupyterLab's
dependencies bring it), and that compiles 38 grammars on import, about 2-3 s, for its
``iri`` string format. The notebook schema uses no string format, so these processes go
without it: jsonschema then simply has no ``iri`` checker. A process that has imported it
already keeps it.
"""

import sys

__all__ = ["skip_iri_checker"]


def skip_iri_checker():
    """Keep jsonschema's optional IRI checker out of this process (see the module docstring)."""
    sys.modules.setdefault("rfc3987_syntax", None)


skip_iri_checker()
