"""Run records: what a line of an experiment's results file holds, validated on read.

A results file is JSON Lines, one record per job. A record is either a result or an error
(``"error": traceback``, an episode that raised); both carry the job's key fields, and the
run machinery (`ballcatch.evaluation.runner`) adds ``job`` (the job's digest) and
``attempt``. Each experiment's records are a `RecordSchema`: two frozen pydantic models, one
per form, that forbid fields they do not name. `completed` reads a file back, one line at a
time, and names the first problem of a bad line in one line (`RecordSchema.problem`).
"""

from __future__ import annotations

import json
import sys
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, create_model

from ballcatch.config import ConfigError, InputModel

#: Fields the run machinery adds to every record; checked after the record's own.
RUN_FIELDS = ("job", "attempt")


class Record(InputModel):
    """The fields of every record: ``job``, the digest of the job it was written for
    (`ballcatch.evaluation.runner.job_digest`; absent in an older version's records), and
    ``attempt`` (1, or 2 for a crashed job run again on resume)."""

    model_config = ConfigDict(strict=True)  # and InputModel's: frozen, no unknown fields

    job: str = ""
    attempt: int = 1


def _type_names(annotation: Any) -> str:
    """``int``, ``int or float``, ... for a field's annotation."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        return " or ".join(_type_names(a) for a in typing.get_args(annotation))
    return getattr(typing.get_origin(annotation) or annotation, "__name__", str(annotation))


@dataclass(frozen=True)
class RecordSchema:
    """An experiment's records: ``result`` the model of a result record, ``error`` that of an
    error record (a record with an ``error`` field is one)."""

    result: type[BaseModel]
    error: type[BaseModel]

    def problem(self, record: object) -> str | None:
        """Why ``record`` is not a valid one, in a few words (None if it is): the first
        missing or mistyped field, the record's own fields before `RUN_FIELDS`."""
        if not isinstance(record, dict):
            return f"expected a JSON object, got {type(record).__name__}"
        model = self.error if "error" in record else self.result
        try:
            model.model_validate(record)
        except ValidationError as failure:
            return _first_problem(model, record, failure)
        return None


def _first_problem(model: type[BaseModel], record: dict, failure: ValidationError) -> str:
    """The problem of the first field in the model's order (`RUN_FIELDS` last, then fields
    the model does not name) among the validation's errors."""
    own = [name for name in model.model_fields if name not in RUN_FIELDS]
    order = {name: rank for rank, name in enumerate([*own, *RUN_FIELDS])}
    errors = sorted(failure.errors(), key=lambda e: order.get(str(e["loc"][0]), len(order)))
    error = errors[0]
    name = str(error["loc"][0])
    if error["type"] == "missing":
        return f"missing {name!r}"
    if error["type"] == "extra_forbidden":
        return f"unexpected field {name!r}"
    names = _type_names(model.model_fields[name].annotation)
    return f"{name!r}: expected {names}, got {record[name]!r:.40}"


def keyed_schema(key: str, kind: type) -> RecordSchema:
    """Records of which only the key is known (``kind``), any other fields allowed."""
    config = ConfigDict(strict=True, extra="allow", frozen=True)
    model = create_model("KeyedRecord", __config__=config, **{key: (kind, ...)},
                         job=(str, ""))  # fmt: skip
    return RecordSchema(model, model)


def warn(message: str) -> None:
    """One warning line on stderr."""
    print(f"ballcatch: warning: {message}", file=sys.stderr)


def cut_torn_line(path: Path) -> None:
    """Cut a JSON Lines file back to its last newline (an interrupted write leaves a torn last
    line; appending to it would merge the next record into it)."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def completed(
    path: Path, key: str = "index", kind: type = int, schema: RecordSchema | None = None
) -> dict:
    """The records already in a JSON Lines results file, by ``kind(record[key])``; a later
    record of a key (a retry) replaces an earlier one. Every line is validated (``schema``,
    default: the key alone, `keyed_schema`): a torn or unreadable last line (an interrupted
    write) is cut off the file with a warning; a bad line before it is an error.

    Raises:
        ConfigError: ``FILE:LINE: not a valid record (why)``.
    """
    done: dict = {}
    if not path.is_file():
        return done
    schema = schema or keyed_schema(key, kind)
    lines = path.read_bytes().split(b"\n")
    keep = 0  # bytes of whole valid lines
    for number, raw in enumerate(lines, 1):
        last = number == len(lines) or (number == len(lines) - 1 and lines[-1] == b"")
        if not raw.strip():
            keep += len(raw) + 1
            continue
        try:
            record = json.loads(raw.decode())
            why = schema.problem(record)
            value = None if why else kind(record[key])
        except (UnicodeDecodeError, json.JSONDecodeError, TypeError, ValueError) as error:
            why = f"not JSON ({error})" if not isinstance(error, TypeError) else str(error)
        if why is None and number == len(lines):
            why = "no newline at its end"  # torn: the write stopped within the line
        if why is not None:
            if last:
                warn(f"{path}:{number}: torn or unreadable last line cut ({why})")
                with path.open("r+b") as f:
                    f.truncate(keep)
                break
            raise ConfigError(
                f"{path}:{number}", f"not a valid record ({why}); remove the line to run it "
                "again, or use another --out directory",
            )  # fmt: skip
        done[value] = record
        keep += len(raw) + 1
    return done
