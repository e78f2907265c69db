"""The model README as the FMU's ``documentation/index.html``, the entry point of an FMU's
documentation in FMI 2.0 and 3.0 alike.

The READMEs are written in a small part of Markdown, and this renders exactly that part:
ATX headings, paragraphs, bulleted and numbered lists (nested by indentation, with paragraphs
and code in an item), tables with a ``|---|`` line, indented and fenced code blocks, code spans,
``**strong**``, ``*emphasis*`` and links. HTML comments (the variable-table markers) are dropped;
any other text is escaped, so nothing in a README becomes markup it did not ask for. A link is
kept when it leaves the FMU for the web (http, https, mailto) or stays on the page (``#...``); a
link into the project's source tree, which the FMU does not carry, becomes its text with the
file named after it. The page needs nothing outside itself: no script, no style sheet, no font.
"""
import html
import re

_COMMENT = re.compile(r"<!--.*?-->\n?", re.S)
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_ITEM = re.compile(r"^( {0,3})([-*+]|\d{1,9}[.)])( +|$)")
_RULE = re.compile(r"^ {0,3}\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_FENCE = re.compile(r"^ {0,3}(```+|~~~+)")
_CODE = re.compile(r"(`+)(.+?)\1", re.S)
_LINK = re.compile(r"\[([^\]]+)\]\(([^()\s]+)\)")
_STRONG = re.compile(r"\*\*(?=\S)(.+?)(?<=\S)\*\*")
_EMPHASIS = re.compile(r"(?<![\w*])\*(?=[^\s*])(.+?)(?<=[^\s*])\*(?![\w*])")
_SCHEMES = ("http://", "https://", "mailto:", "#")
STYLE = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em;line-height:1.45}"
         "table{border-collapse:collapse}th,td{border:1px solid #999;padding:.2em .5em;vertical-align:top}"
         "pre{background:#f4f4f4;padding:.6em;overflow-x:auto}code{background:#f4f4f4}")


def slug(text):
    """The id of a heading, as GitHub gives it, so that the READMEs' ``#...`` links work."""
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


def inline(text):
    """``text`` (one block's lines) as escaped HTML with its code spans, strong, emphasis and links."""
    spans = []

    def keep(match):
        spans.append(f"<code>{html.escape(match.group(2).strip() or match.group(2))}</code>")
        return f"\0{len(spans) - 1}\0"

    text = html.escape(_CODE.sub(keep, text))

    def link(match):
        label, target = match.group(1), match.group(2)
        if target.startswith(_SCHEMES):
            return f'<a href="{target}">{label}</a>'
        path = target.lstrip("./")
        named = path.partition("#")[0] in label  # "[docs/model.md](../docs/model.md)" names it already
        return f"{label} (in the project's sources)" if named else \
            f"{label} (<code>{path}</code> in the project's sources)"

    text = _EMPHASIS.sub(r"<em>\1</em>", _STRONG.sub(r"<strong>\1</strong>", _LINK.sub(link, text)))
    return re.sub(r"\0(\d+)\0", lambda match: spans[int(match.group(1))], text)


def _cells(line):
    """The cells of a table line, split at the bars outside code spans."""
    line = line.strip()
    line = line[1:] if line.startswith("|") else line
    line = line[:-1] if line.endswith("|") and not line.endswith("\\|") else line
    cells, current, ticks = [], "", 0
    for character in line:
        ticks = ticks ^ 1 if character == "`" else ticks
        if character == "|" and not ticks:
            cells.append(current.strip())
            current = ""
        else:
            current += character
    return cells + [current.strip()]


def _indent(line):
    return len(line) - len(line.lstrip(" "))


def _starts_block(lines, index):
    """Whether ``lines[index]`` starts a block other than a paragraph, which ends a paragraph."""
    line = lines[index]
    return bool(_HEADING.match(line) or _ITEM.match(line) or _FENCE.match(line)
                or (line.lstrip().startswith("|") and index + 1 < len(lines) and _RULE.match(lines[index + 1])))


def _list(lines, index):
    """(HTML of the list at ``lines[index]``, the index after it)."""
    first = _ITEM.match(lines[index])
    ordered = first.group(2)[0].isdigit()
    items, loose = [], False
    while index < len(lines):
        match = _ITEM.match(lines[index])
        if not match or _indent(lines[index]) != len(first.group(1)) or match.group(2)[0].isdigit() != ordered:
            break
        width = len(match.group(0)) if match.group(3) else len(match.group(0)) + 1
        body = [lines[index][width:]]
        index += 1
        while index < len(lines):
            line = lines[index]
            if line.strip() and _indent(line) >= width:
                body.append(line[width:])
            elif not line.strip() and index + 1 < len(lines) and lines[index + 1].strip() \
                    and _indent(lines[index + 1]) >= width:
                body.append("")
                loose = True
            else:
                break
            index += 1
        items.append(body)
        if index < len(lines) and not lines[index].strip() and index + 1 < len(lines) \
                and _ITEM.match(lines[index + 1]) and _indent(lines[index + 1]) == len(first.group(1)):
            loose, index = True, index + 1  # a blank line between items
    tag = "ol" if ordered else "ul"
    start = int(first.group(2)[:-1]) if ordered else 1
    rendered = []
    for body in items:
        inner = blocks(body)
        if not loose and inner.startswith("<p>"):
            inner = inner[3:].replace("</p>", "", 1)
        rendered.append(f"<li>{inner}</li>")
    attribute = f' start="{start}"' if ordered and start != 1 else ""
    return f"<{tag}{attribute}>\n" + "\n".join(rendered) + f"\n</{tag}>", index


def blocks(lines):
    """The HTML of the Markdown ``lines`` (a list of lines without their ends)."""
    out, index = [], 0
    while index < len(lines):
        line = lines[index]
        if not line.strip():
            index += 1
        elif heading := _HEADING.match(line):
            level, text = len(heading.group(1)), heading.group(2)
            out.append(f'<h{level} id="{html.escape(slug(text))}">{inline(text)}</h{level}>')
            index += 1
        elif fence := _FENCE.match(line):
            end = next((k for k in range(index + 1, len(lines)) if lines[k].strip().startswith(fence.group(1))),
                       len(lines))
            out.append("<pre><code>" + html.escape("\n".join(lines[index + 1:end])) + "</code></pre>")
            index = end + 1
        elif _indent(line) >= 4:
            code = []
            while index < len(lines) and (_indent(lines[index]) >= 4 or not lines[index].strip()):
                code.append(lines[index][4:])
                index += 1
            while code and not code[-1].strip():
                code.pop()
            out.append("<pre><code>" + html.escape("\n".join(code)) + "</code></pre>")
        elif _ITEM.match(line):
            rendered, index = _list(lines, index)
            out.append(rendered)
        elif line.lstrip().startswith("|") and index + 1 < len(lines) and _RULE.match(lines[index + 1]):
            head = "".join(f"<th>{inline(cell)}</th>" for cell in _cells(line))
            rows, index = [], index + 2
            while index < len(lines) and lines[index].lstrip().startswith("|"):
                rows.append("<tr>" + "".join(f"<td>{inline(cell)}</td>" for cell in _cells(lines[index])) + "</tr>")
                index += 1
            out.append(f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n" + "\n".join(rows) + "\n</tbody>\n</table>")
        else:
            paragraph = [line.strip()]
            index += 1
            while index < len(lines) and lines[index].strip() and not _starts_block(lines, index):
                paragraph.append(lines[index].strip())
                index += 1
            out.append(f"<p>{inline(chr(10).join(paragraph))}</p>")
    return "\n".join(out)


def document(markdown, title):
    """A whole HTML page of the Markdown text ``markdown``, titled ``title``."""
    body = blocks(_COMMENT.sub("", markdown).expandtabs(4).splitlines())
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{html.escape(title)}</title>\n'
            f"<style>{STYLE}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n")
