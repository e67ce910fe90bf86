"""Where a body comes from: the four sources of an ``embody_request``."""
import re

_ID = re.compile(r"[0-9a-f]{32}")


class GenomeRef:
    """A body source. Build one with a class method:

    - ``GenomeRef.top_of_lineage("0-7886132e")``: the best genome of that
      lineage (labels as ``/api/lineage`` shows them);
    - ``GenomeRef.genome(id)``: that genome (32 lower-case hex digits);
    - ``GenomeRef.top()``: the best genome of all runs;
    - ``GenomeRef.random()``: a fresh random genome.
    """

    __slots__ = ("source", "ref")

    def __init__(self, source, ref=None):
        if source not in ("lineage", "genome", "top", "random"):
            raise ValueError(f"body source {source!r}: lineage, genome, top "
                             "or random")
        self.source = source
        self.ref = ref

    @classmethod
    def top_of_lineage(cls, label):
        if not isinstance(label, str) or not label.strip():
            raise ValueError(f"lineage label {label!r}: a label such as "
                             "0-7886132e is needed")
        return cls("lineage", label)

    @classmethod
    def genome(cls, genome_id):
        if not isinstance(genome_id, str) or not _ID.fullmatch(genome_id):
            raise ValueError(f"genome id {genome_id!r}: 32 lower-case hex "
                             "digits are needed")
        return cls("genome", genome_id)

    @classmethod
    def top(cls):
        return cls("top")

    @classmethod
    def random(cls):
        return cls("random")

    def to_json(self):
        """The ``body`` member of an embody_request."""
        if self.source == "lineage":
            return {"source": "lineage", "founder": self.ref}
        if self.source == "genome":
            return {"source": "genome", "id": self.ref}
        return {"source": self.source}

    def __eq__(self, other):
        return (isinstance(other, GenomeRef) and
                (self.source, self.ref) == (other.source, other.ref))

    def __hash__(self):
        return hash((self.source, self.ref))

    def __repr__(self):
        if self.source == "lineage":
            return f"GenomeRef.top_of_lineage({self.ref!r})"
        if self.source == "genome":
            return f"GenomeRef.genome({self.ref!r})"
        return f"GenomeRef.{self.source}()"
