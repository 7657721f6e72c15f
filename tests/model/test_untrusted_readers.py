"""Property tests: every reader of a file from elsewhere answers anything with a result or one saeda error.

Label CSVs, rig TOML files, a session's zarr.json, window parameters, and the window
transform and fitted state read back from a run. Nothing but `SaedaError` (and its
subclasses, which the CLI prints as one line) may come out, whatever the bytes.
"""

from __future__ import annotations

import json
import shutil
import string
from pathlib import Path

import pytest
from dataset_helpers import make_session
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from saeda_collect.config import load_rig
from saeda_collect.errors import SaedaError
from saeda_collect.labels.csvfile import columns, read_label_csv
from saeda_collect.session.reader import Session
from saeda_collect.session.verify import verify
from saeda_collect.windows import WindowParams
from saeda_model.methods.model import Fitted
from saeda_model.transform import WindowTransform

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=5),
    max_leaves=20,
)
cells = st.one_of(
    st.text(max_size=12), st.integers().map(str), st.floats().map(str), st.sampled_from(["", "tiles", "1", "-3", "nan", "1e400"])
)


def refuses_or_reads(read, *args):
    try:
        return read(*args)
    except SaedaError:
        return None


@SETTINGS
@given(st.binary(max_size=400))
def test_label_csv_of_any_bytes(tmp_path, data):
    path = tmp_path / "labels.csv"
    path.write_bytes(data)
    refuses_or_reads(read_label_csv, path)


@SETTINGS
@given(
    st.lists(st.sampled_from(columns()), min_size=1, max_size=6, unique=True), st.lists(st.lists(cells, min_size=0, max_size=7), max_size=5)
)
def test_label_csv_of_known_columns_and_any_cells(tmp_path, header, rows):
    path = tmp_path / "labels.csv"

    def quote(v):
        return '"' + v.replace('"', '""') + '"'

    path.write_text("\n".join([",".join(header), *(",".join(map(quote, r)) for r in rows)]) + "\n", encoding="utf-8")
    requests = refuses_or_reads(read_label_csv, path)
    for request in requests or []:
        assert isinstance(request.label, str) and (request.window is None or isinstance(request.window, int))


@SETTINGS
@given(st.text(alphabet=string.printable, max_size=300))
def test_rig_toml_of_any_text(tmp_path, text):
    path = tmp_path / "rig.toml"
    path.write_text(text)
    refuses_or_reads(load_rig, path)


@SETTINGS
@given(st.dictionaries(st.text(max_size=10), json_values, max_size=4), st.sampled_from(["hps3d", "walabot", "simulated", "x"]))
@pytest.mark.slow
def test_rig_toml_of_any_sensor_table(tmp_path, table, driver):
    sensor = {"driver": driver, **{k: v for k, v in table.items() if isinstance(v, (str, int, float, bool))}}
    lines = ["[sensors.lidar]", *(f"{k} = {json.dumps(v)}" for k, v in sensor.items() if k.isidentifier())]
    path = tmp_path / "rig.toml"
    path.write_text("\n".join(lines) + "\n")
    refuses_or_reads(load_rig, path)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("untrusted"), "tiles", 4.0)


@SETTINGS
@given(json_values)
@pytest.mark.slow
def test_a_session_whose_attributes_are_anything(pristine, tmp_path, attributes):
    session = tmp_path / "s"
    shutil.rmtree(session, ignore_errors=True)
    shutil.copytree(pristine, session)
    doc = json.loads((session / "zarr.json").read_text())
    doc["attributes"] = attributes
    (session / "zarr.json").write_text(json.dumps(doc))
    refuses_or_reads(Session, session)
    assert isinstance(verify(session), list)


@SETTINGS
@given(json_values)
@pytest.mark.slow
def test_window_parameters_of_anything(d):
    refuses_or_reads(WindowParams.from_dict, d)


@SETTINGS
@given(json_values)
def test_a_run_transform_and_fitted_state_of_anything(d):
    refuses_or_reads(WindowTransform.from_dict, d)
    refuses_or_reads(Fitted.from_dict, d)
