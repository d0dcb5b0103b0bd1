"""RenderContext -> generated files: the one jinja2 Environment of bgc.

The environment is fixed here once (templates from the installed package, strict undefined
variables, block-tag whitespace trimmed, no HTML escaping), so every generated file is laid out by
the same rules.  Which templates a target renders, and the file each becomes, is ``TEMPLATES``.
"""

from __future__ import annotations

import jinja2

from .. import contract
from .context import RenderContext
from .records import DriverContext, FmiContext

__all__ = ["ENVIRONMENT", "TEMPLATES", "DRIVER_TEMPLATE", "FMU_TEMPLATES", "render", "render_driver", "render_fmu",
           "RUNTIME_TEMPLATE", "render_runtime"]

ENVIRONMENT = jinja2.Environment(
    loader=jinja2.PackageLoader("bgc", "templates"),
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
    autoescape=False,
)
#: the native integrators, numbered in this order by the C templates (``BGC_METHOD_<NAME>``)
ENVIRONMENT.globals["native_methods"] = contract.NATIVE_METHODS

#: target -> (template, file-name suffix) pairs; the file is ``<prefix><suffix>``.
TEMPLATES = {
    "python": (("python/model.py.j2", ".py"),),
    "c": (("c/model.h.j2", ".h"), ("c/model.c.j2", ".c")),
}

#: the standalone simulation driver of the C target (``bgc compile --main``): template, suffix
DRIVER_TEMPLATE = ("c/main.c.j2", "_main.c")

#: whole simulation runs in C for ``bgc.simulate`` (built into the C backend's library): template, suffix
RUNTIME_TEMPLATE = ("c/runtime.c.j2", "_runtime.c")

#: the FMI 2.0 export (``bgc compile --target fmu``): template -> path in the FMU, ``{prefix}`` the model's
FMU_TEMPLATES = (("fmi/fmi2.c.j2", "sources/{prefix}_fmi2.c"), ("fmi/modelDescription.xml.j2", "modelDescription.xml"))


def render(ctx: RenderContext) -> dict[str, str]:
    """Render every template of ``ctx.target``: relative file name -> text."""
    return {f"{ctx.prefix}{suffix}": ENVIRONMENT.get_template(name).render(ctx=ctx)
            for name, suffix in TEMPLATES[ctx.target]}


def render_driver(ctx: RenderContext, driver: DriverContext) -> dict[str, str]:
    """Render the C simulation driver of the model of ``ctx``: ``{"<prefix>_main.c": text}``."""
    name, suffix = DRIVER_TEMPLATE
    return {f"{ctx.prefix}{suffix}": ENVIRONMENT.get_template(name).render(ctx=ctx, driver=driver)}


def render_runtime(runtime) -> dict[str, str]:
    """Render the simulation runtime of a model: ``{"<prefix>_runtime.c": text}``; ``runtime`` is a
    ``RuntimeContext`` (it stands for the model's context too: the integrator reads its prefix,
    macro prefix and status codes only)."""
    name, suffix = RUNTIME_TEMPLATE
    return {f"{runtime.prefix}{suffix}": ENVIRONMENT.get_template(name).render(ctx=runtime, runtime=runtime)}


def render_fmu(ctx: RenderContext, fmi: FmiContext) -> dict[str, str]:
    """Render the FMI C API and the model description of the model of ``ctx``: path in the FMU -> text."""
    return {path.format(prefix=ctx.prefix): ENVIRONMENT.get_template(name).render(ctx=ctx, fmi=fmi)
            for name, path in FMU_TEMPLATES}
