"""The README's Python snippets run as written."""

import importlib.util
import re
import warnings
from pathlib import Path

import pytest
from sklearn.exceptions import ConvergenceWarning

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.skipif(not README.exists(), reason="README.md not found")
def test_readme_python_snippets_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert blocks, "no python snippet found in README.md"
    namespace = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for block in blocks:  # later snippets use names from earlier ones
            if (
                "distributed" in block
                and importlib.util.find_spec("distributed") is None
            ):
                continue  # the Dask snippet needs the optional dask extra
            exec(compile(block, str(README), "exec"), namespace)
    assert namespace["search"].best_params_
