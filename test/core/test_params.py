"""The parameter schema, its validation, and config/wifi_loop_closure.yaml."""

from pathlib import Path

import pytest

from wifi_loop_closure import params
from wifi_loop_closure.params import Config, ParameterError, load_config

REPO = Path(__file__).resolve().parents[2]
PARAMS_FILE = REPO / "config" / "wifi_loop_closure.yaml"


def test_every_default_is_valid():
    for p in params.SCHEMA:
        assert params.validate(p.name, p.default) == p.default, p.name
        assert p.description, p.name


def test_names_are_unique_and_sectioned():
    names = [p.name for p in params.SCHEMA]
    assert len(names) == len(set(names))
    assert all("." in n for n in names)


def test_params_file_holds_exactly_the_defaults():
    cfg = load_config(PARAMS_FILE)
    assert cfg.as_dict() == Config().as_dict()
    assert set(params.read_params_file(PARAMS_FILE)) == {p.name for p in params.SCHEMA}
    assert PARAMS_FILE.read_text() == params.to_params_yaml(), (
        "config/wifi_loop_closure.yaml is out of date: regenerate with "
        "python -c 'from wifi_loop_closure.params import to_params_yaml; "
        'print(to_params_yaml(), end="")\''
    )


@pytest.mark.parametrize(
    "name,value,fragment",
    [
        ("detection.min_similarity", 1.5, "outside"),
        ("detection.min_similarity", "high", "must be a number"),
        ("detection.min_similarity", float("nan"), "finite"),
        ("verification.window_size", 2.5, "integer"),
        ("similarity.formula", "cosine", "one of"),
        ("fingerprint.drop_locally_administered", 1, "true or false"),
        ("fingerprint.bssid_deny", "aa:bb", "list of strings"),
        ("no.such_parameter", 1, "unknown parameter"),
    ],
)
def test_invalid_values_name_the_parameter(name, value, fragment):
    with pytest.raises(ParameterError) as exc:
        Config({name: value})
    assert name in str(exc.value) and fragment in str(exc.value)


def test_node_section_overrides_wildcard(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    detection: {min_similarity: 0.4}\n"
        "loop_closure:\n  ros__parameters:\n    detection: {min_similarity: 0.5}\n"
        "    use_sim_time: true\n"
    )
    assert load_config(f)["detection.min_similarity"] == 0.4
    assert load_config(f, node="loop_closure")["detection.min_similarity"] == 0.5


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**: [1, 2\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_config(bad)
    nosec = tmp_path / "nosec.yaml"
    nosec.write_text("/**:\n  detection: {}\n")
    with pytest.raises(ParameterError, match="ros__parameters"):
        load_config(nosec)


def test_section_access_and_replace():
    cfg = Config()
    assert cfg.section("detection").min_similarity == 0.3
    assert cfg.replace(detection__min_similarity=0.5).section("detection").min_similarity == 0.5
    with pytest.raises(ParameterError):
        cfg.section("nope")


def test_sections_are_typed_frozen_and_hold_the_config_values():
    import dataclasses

    from wifi_loop_closure.core.params import BackendParams, VerificationParams
    from wifi_loop_closure.scanner.params import ScannerParams

    cfg = Config({"backend.robust_kernel": "huber", "scanner.airodump_extra_args": ["-a"]})
    b = cfg.section("backend")
    assert isinstance(b, BackendParams) and b.robust_kernel == "huber"
    assert cfg.section("backend") is b  # built once per Config
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.robust_kernel = "none"
    assert cfg.section("scanner").airodump_extra_args == ("-a",)  # lists become tuples
    assert isinstance(cfg.section("scanner"), ScannerParams)
    # the defaults are the dataclass defaults, and every field is a parameter
    assert VerificationParams() == Config().section("verification")
    for section in params.SECTIONS:
        names = {f"{section.NAME}.{f.name}" for f in dataclasses.fields(section)}
        assert names == {p.name for p in params.SCHEMA if p.section == section.NAME}


def test_the_core_knows_only_its_own_sections():
    from wifi_loop_closure.core import params as core_params

    assert core_params.Config()["detection.min_similarity"] == 0.3
    with pytest.raises(ParameterError, match="unknown parameter 'scanner.backend'"):
        core_params.Config({"scanner.backend": "iw"})
    with pytest.raises(ParameterError, match="unknown parameter section 'ros'"):
        core_params.Config().section("ros")
    assert isinstance(Config({"scanner.backend": "nmcli"}), core_params.Config)
