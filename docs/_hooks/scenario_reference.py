"""mkdocs hook: renders the scenario-file reference from the code into scenario-file.md at
build time (``jaxauv.scenario_reference.reference_markdown``), so the page cannot drift from the
defaults and the validator."""

MARKER = "<!-- scenario-file-reference -->"


def on_page_markdown(markdown, page, config, files):
    if MARKER not in markdown:
        return markdown
    from jaxauv.scenario_reference import reference_markdown

    return markdown.replace(MARKER, reference_markdown())
