"""Metadata values: strings as themselves, other values as JSON, and both decoded back."""

from quadcal.record.metadata import metadata_section, metadata_value


def test_strings_stay_plain_and_other_values_are_json():
    section = metadata_section({"command": "run-mpc", "seed": 0, "ok": True, "none": None,
                                "speed": [0.3, 0.0], "provenance": {"git": "abc"}})
    assert section == {"command": "run-mpc", "seed": "0", "ok": "true", "none": "null", "speed": "[0.3,0.0]",
                       "provenance": '{"git":"abc"}'}


def test_values_decode_back_and_old_double_encoded_strings_too():
    assert metadata_value("run-mpc") == "run-mpc"
    assert metadata_value('"run-mpc"') == "run-mpc"  # a log written before plain strings
    assert metadata_value("[0.3,0.0]") == [0.3, 0.0] and metadata_value("null") is None
    assert metadata_value("2026-12-19T21:00:00+00:00") == "2026-12-19T21:00:00+00:00"
