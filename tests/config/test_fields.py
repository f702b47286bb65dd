from dataclasses import dataclass, fields

from marl_gn.config import field_docs, setting
from marl_gn.config.fields import describe_constraints


@dataclass
class Base:
    a: int = 1
    "Doc of a,\n    on two lines."
    b: int = 2


@dataclass
class Child(Base):
    c: int = setting(3, ge=0, lt=10)
    "Doc of c."


def test_field_docs_reads_attribute_docstrings_including_bases():
    assert field_docs(Child) == {"a": "Doc of a,\non two lines.", "c": "Doc of c."}


def test_describe_constraints():
    c = next(f for f in fields(Child) if f.name == "c")
    assert describe_constraints(c) == ">= 0, < 10"
