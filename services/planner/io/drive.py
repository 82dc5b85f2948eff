"""The LALR loop for HDDL: lark's parse table and callbacks, driven by one tight loop fused with the lexer.

lark computes the parse table from ``hddl.lark`` and builds the rule callbacks (our transformer behind
its child filters); this module only replaces its general-purpose driver, which pays per token for a
generator hand-off, a method call and the hooks of interactive parsing. The loop here lexes and shifts in
one place, with the same contextual lexing as :class:`~services.planner.io.lexer.HddlLexer`.

It knows no error reporting: on any input the table does not accept it raises :class:`Unparsed`, and the
caller parses the text again through lark's own loop, whose exceptions (with the expected terminals and
the position) make the messages. A valid file never takes that path.
"""

from __future__ import annotations

from typing import Any

from lark import Lark
from lark.parse_tree_builder import ExpandSingleChild
from lark.parsers.lalr_analysis import Shift

from services.planner.io.lexer import HddlLexer, token_at


class Unparsed(Exception):
    """The text is not in the language (lark's own loop says why)."""


class Driver:
    """Parses with the tables of one ``Lark`` instance (LALR, ``HddlLexer``, transformer built in)."""

    def __init__(self, lark: Lark, start: str = "start") -> None:
        parser = lark.parser.parser.parser  # ParsingFrontend -> LALR_Parser -> _Parser
        table = parser.parse_table
        self.start_state = table.start_states[start]
        self.end_state = table.end_states[start]
        self.lexer: HddlLexer = lark.parser.lexer
        # Each rule once, as (length of its expansion, the nonterminal it makes, its callback); a rule
        # that only renames its one child (``?rule: child``) gets no callback: its value is the child's.
        rules = {
            rule: (
                len(rule.expansion),
                rule.origin.name,
                None if isinstance(cb, ExpandSingleChild) and len(rule.expansion) == 1 else cb,
            )
            for rule, cb in parser.callbacks.items()
        }
        # The table with each reduction's rule already looked up (lark's rules hash in Python):
        # a shift is (None, next state), a reduction the rule's triple.
        self.actions: dict[int, dict[str, tuple[Any, ...]]] = {
            state: {
                term: (None, arg) if action is Shift else rules[arg] for term, (action, arg) in row.items()
            }
            for state, row in table.states.items()
        }

    def parse(self, text: str) -> Any:
        """The start rule's value for ``text``; raises ``Unparsed`` if the text is not accepted."""
        actions, lexer = self.actions, self.lexer
        by_state = lexer.by_state
        state_stack = [self.start_state]
        values: list[Any] = []
        end = len(text)
        pos, line, line_start = 0, 1, 0
        while True:
            state = state_stack[-1]
            pattern = by_state.get(state)
            if pattern is None:
                pattern = lexer.pattern(state, actions[state])
            m = pattern.match(text, pos)
            if m is None:
                pos, line, line_start = lexer.skip_blank(text, pos, line, line_start)
                if pos >= end:
                    break
                raise Unparsed
            token, pos, line, line_start = token_at(m, text, pos, line, line_start)
            kind = token.type
            while True:  # reduce as far as the token allows, then shift it
                found = actions[state].get(kind)
                if found is None:
                    raise Unparsed
                if found[0] is None:
                    state_stack.append(found[1])
                    values.append(token)
                    break
                size, origin, callback = found
                if callback is None:  # the child's value stands for the rule
                    state_stack.pop()
                else:
                    if size:
                        children = values[-size:]
                        del state_stack[-size:]
                        del values[-size:]
                    else:
                        children = []
                    values.append(callback(children))
                state = actions[state_stack[-1]][origin][1]  # a goto: always a shift
                state_stack.append(state)
        return self._finish(state_stack, values)

    def _finish(self, state_stack: list[int], values: list[Any]) -> Any:
        """Reduce at the end of the input until the start rule is complete."""
        actions = self.actions
        while True:
            found = actions[state_stack[-1]].get("$END")
            if found is None or found[0] is None:  # lark's table never shifts the end marker
                raise Unparsed
            size, origin, callback = found
            if callback is None:
                state_stack.pop()
            else:
                children = values[-size:] if size else []
                if size:
                    del state_stack[-size:]
                    del values[-size:]
                values.append(callback(children))
            state = actions[state_stack[-1]][origin][1]
            state_stack.append(state)
            if state == self.end_state:
                return values[-1]
