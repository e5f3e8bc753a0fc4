"""The toolkit for stage authors, above all anatomy templates: the embedded contour tree
(``body_graph``), centre lines, girdles and joint placement (``anatomy``), trunk and limb
chains (``limbs``), head and neck, and parameter checks. Its public API is the names in
each module's ``__all__``, listed in docs/templates.md, and is versioned with
:data:`TOOLKIT_VERSION`: a change of its major number means a signature changed.
"""


#: version of the toolkit's public API: the major number changes when a signature does
TOOLKIT_VERSION = "1.0"
