"""A strict HTML structure check for the report tests (stdlib html.parser): every element that must be
closed is closed in order, and the scripts a page holds are only the report's own."""

from __future__ import annotations

from html.parser import HTMLParser

VOID = {"meta", "link", "img", "br", "hr", "input", "source", "wbr", "col", "area", "base", "embed", "track"}
# elements the report never leaves to implicit closing
STRICT = {"html", "head", "body", "table", "thead", "tbody", "tfoot", "tr", "td", "th", "div", "section", "script",
          "figure", "details", "summary", "ul", "ol", "li", "dl", "a", "nav", "footer", "h1", "h2", "p", "pre", "code"}


class Checker(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.scripts: list[dict] = []
        self.tags: list[str] = []
        self.links: list[str] = []
        self.images: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if tag == "script":
            self.scripts.append(a)
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        if tag == "img":
            self.images.append(a.get("src", ""))
        for k in a:
            if k.startswith("on"):
                self.errors.append(f"event handler attribute {k} on <{tag}>")
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack:
            self.errors.append(f"</{tag}> with nothing open")
            return
        if self.stack[-1] != tag:
            if tag in STRICT or self.stack[-1] in STRICT:
                self.errors.append(f"</{tag}> closes <{self.stack[-1]}> (open: {self.stack[-4:]})")
            while self.stack and self.stack[-1] != tag:
                self.stack.pop()
        if self.stack:
            self.stack.pop()


def check_page(text: str) -> Checker:
    c = Checker()
    c.feed(text)
    c.close()
    if c.stack:
        c.errors.append(f"unclosed at the end: {c.stack}")
    return c
