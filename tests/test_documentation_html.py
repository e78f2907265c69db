"""documentation/index.html in every FMU (fmu_framework/readme_html.py): the model README as a
page that html.parser reads with every element closed in order, with a table row for each
variable of the FMU's own modelDescription.xml (read here with ElementTree), the README's
headings and every word of its text; and a README's markup that is not Markdown stays text."""
import re
import zipfile
from html.parser import HTMLParser
from xml.etree import ElementTree

import pytest

from fmu_framework import readme_html

VOID = {"meta", "br", "hr", "img"}


class Page(HTMLParser):
    """The elements, headings, table rows and text of a page; an end tag that closes another
    element than the last one opened is an error."""

    def __init__(self, text):
        super().__init__(convert_charrefs=True)
        self.stack, self.tags, self.headings, self.rows, self.text = [], [], [], [], []
        self.attributes, self._cell, self._row, self._heading = [], None, None, None
        self.feed(text)
        self.close()
        assert self.stack == [], f"elements never closed: {self.stack}"

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attributes += attrs
        if tag not in VOID:
            self.stack.append(tag)
        if tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        elif re.fullmatch(r"h[1-6]", tag):
            self._heading = []

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
        self.stack.pop()
        if tag in ("td", "th"):
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr":
            self.rows.append(self._row)
        elif re.fullmatch(r"h[1-6]", tag):
            self.headings.append("".join(self._heading))
            self._heading = None

    def handle_data(self, data):
        self.text.append(data)
        for part in (self._cell, self._heading):
            if part is not None:
                part.append(data)


def _variables(xml):
    """(name, causality) of every variable of a modelDescription, FMI 2.0 or 3.0."""
    variables = ElementTree.fromstring(xml).find("ModelVariables")
    return [(variable.get("name"), variable.get("causality")) for variable in variables]


def _readme_words(markdown):
    """The words of a README a reader sees: without its HTML comments and its links' targets."""
    markdown = re.sub(r"<!--.*?-->", "", markdown, flags=re.S)
    markdown = re.sub(r"\]\([^)]*\)", "]", markdown)
    return set(re.findall(r"[A-Za-z0-9_]+", markdown))


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_every_fmu_has_its_readme_as_a_page_with_a_row_for_each_variable(fmi, fmus, fmus3):
    for model, path in (fmus if fmi == "2" else fmus3).items():
        with zipfile.ZipFile(path) as fmu:
            page = Page(fmu.read("documentation/index.html").decode("utf-8"))
            markdown = fmu.read("documentation/README.md").decode("utf-8")
            xml = fmu.read("modelDescription.xml")
        assert page.tags[:4] == ["html", "head", "meta", "title"] and "script" not in page.tags, model
        rows = {row[0]: row for row in page.rows}
        for name, causality in _variables(xml):
            assert name in rows, (model, name)
            assert rows[name][3] == causality, (model, name, rows[name])
        assert rows["Variable"] == ["Variable", "Start", "Unit", "Causality", "Variability", "Description"]
        headings = [line.lstrip("#").strip().replace("`", "") for line in markdown.splitlines()
                    if re.match(r"#{1,6} ", line)]
        assert page.headings == headings, model
        text = " ".join(page.text)  # a space between elements: <th>Variable</th><th>Start</th> are two words
        assert _readme_words(markdown) - set(re.findall(r"[A-Za-z0-9_]+", text)) == set(), model


def test_markup_in_a_readme_is_text_and_only_web_links_stay_links():
    markdown = ("# Title <b>bold</b>\n\nA <script>alert(1)</script> & `<i>` [web](https://example.org/a?b=1&c=2) "
                "[bad](javascript:alert(1)) [file](../docs/model.md#2-x) **strong** *em* 2*3*4\n\n"
                "| a | b |\n|---|---|\n| `x|y` | <img src=x onerror=alert(1)> |\n\n    <code block>\n\n"
                "- one\n  - nested\n- two\n\n3. third\n4. fourth\n")
    page = Page(readme_html.document(markdown, "T<itle>"))
    assert set(page.tags) == {"html", "head", "meta", "title", "style", "body", "h1", "p", "code", "a", "strong", "em",
                              "table", "thead", "tbody", "tr", "th", "td", "pre", "ul", "li", "ol"}
    text = "".join(page.text)
    for shown in ("Title <b>bold</b>", "<script>alert(1)</script> & <i>", "<img src=x onerror=alert(1)>",
                  "<code block>", "T<itle>", "2*3*4", "bad", "file (docs/model.md#2-x in the project's sources)"):
        assert shown in text, shown
    assert [value for name, value in page.attributes if name == "href"] == ["https://example.org/a?b=1&c=2"]
    assert page.rows == [["a", "b"], ["x|y", "<img src=x onerror=alert(1)>"]]
    assert page.headings == ["Title <b>bold</b>"]
    assert page.tags.count("ul") == 2 and page.tags.count("li") == 5 and page.tags.count("ol") == 1
    assert '<ol start="3">' in readme_html.document(markdown, "T")
