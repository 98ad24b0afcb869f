"""Helpers shared by the CLI tests."""


def one_line_error(capsys, fragment: str) -> str:
    """The command's stderr, checked to be one line, naming `fragment`, with no traceback."""
    err = capsys.readouterr().err
    assert fragment in err, err
    assert "Traceback" not in err
    assert err.strip().count("\n") == 0, err
    return err
