"""The viewer's one message schema, TF messages and binary volume payloads."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest

from dvao.tf.transfer_function import TransferFunction
from dvao.viewer import protocol
from dvao.viewer.protocol import ProtocolError

EXAMPLES = json.loads(
    (protocol.SCHEMA_PATH.parent / "frontend" / "test" / "protocol_examples.json").read_text()
)


def test_schema_is_valid_json_schema():
    jsonschema.Draft202012Validator.check_schema(protocol.schema())


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda e: f"{e['name']}-{e['valid']}")
def test_examples_shared_with_the_client_validator(example):
    # The front end's validator (frontend/src/schema.ts) is tested on the same examples.
    if example["valid"]:
        protocol.validate(example["name"], example["message"])
    else:
        with pytest.raises(ProtocolError) as err:
            protocol.validate(example["name"], example["message"])
        assert err.value.status == 400 and example["name"] in err.value.message


def test_tf_message_round_trip_keeps_the_lookup_table():
    tf = TransferFunction(
        np.array([[0.0, 0.0], [0.3, 0.7], [1.0, 0.2]]),
        np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0]]),
        name="t",
    )
    back = protocol.tf_from_message(json.loads(json.dumps(protocol.tf_to_message(tf))))
    np.testing.assert_array_equal(back.lookup_table(), tf.lookup_table())
    np.testing.assert_array_equal(back.color_table(), tf.color_table())
    assert back.name == "t"


def test_unsorted_points_are_a_400_naming_the_problem():
    with pytest.raises(ProtocolError) as err:
        protocol.tf_from_message({"opacity": [[0.5, 0.0], [0.2, 1.0]], "color": []})
    assert err.value.status == 400 and "sorted" in err.value.message


def test_parse_json_refuses_non_json():
    with pytest.raises(ProtocolError) as err:
        protocol.parse_json(b"{not json", "AORequest")
    assert err.value.status == 400


def test_volume_payload_is_little_endian_float16_with_shape():
    data = np.random.default_rng(0).random((3, 4, 5), dtype=np.float32)
    body, headers = protocol.volume_payload(data)
    assert headers == {"X-Dvao-Shape": "3,4,5", "X-Dvao-Dtype": "float16"}
    back = np.frombuffer(body, dtype="<f2").reshape(3, 4, 5)
    np.testing.assert_allclose(back, data, atol=2**-11)


def test_histogram_counts_every_voxel_in_its_bin():
    data = np.array([0.0, 0.0, 0.5, 1.0, 0.999], dtype=np.float32)
    h = protocol.histogram(data, bins=4)
    assert h == {"bins": 4, "counts": [2, 0, 1, 2]}
