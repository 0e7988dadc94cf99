"""The grammar files of tiarapost (``*.lark``), installed as package ``tiarapost.grammars``.

Load them with :func:`tiarapost.grammar_text`; never copy the syntax into Python.
"""
