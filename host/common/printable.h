// Text from outside the process (a file name, a board's name or NAK reason) as it may be printed on a
// terminal: the one escaping function of the host tool.
#pragma once
#include <string>

namespace ballcal
{

// `s` with every byte that could move the cursor, recolour or retitle a terminal, or split a line,
// written C-style: \n, \r, \t, other control bytes (C0, DEL) and bytes that are not UTF-8 as \xHH, the C1
// controls (U+0080..U+009F) as the \xHH of their two bytes, and the Unicode line separators and
// bidirectional overrides (U+2028, U+2029, U+202A..U+202E, U+2066..U+2069) as \uXXXX. Printable UTF-8
// (an accented name, a CJK folder) is kept as it is.
// escape_backslash: '\' itself as "\\", so that the escaped text reads back unambiguously (the default,
// for a name put into a message); false for a message that may already hold escaped names (the CLI's
// last print of an error): then printable() changes nothing in text it already escaped.
std::string printable(const std::string &s, bool escape_backslash = true);
// Whether `s` is valid UTF-8 (what a JSON string must hold).
bool valid_utf8(const std::string &s);

} // namespace ballcal
