// OpenCV FileStorage XML camera files (common/camera.h's readers take .xml too).
#include <map>
#include <string>
#include <vector>

#include "common/camera_raw.h"
#include "common/input.h"

namespace ballcal
{

// ---- FileStorage XML -------------------------------------------------------------------------------------
// What `cv::FileStorage fs("cam.xml", WRITE)` writes, read by a small bounded parser rather than OpenCV's
// (as JSON is read with nlohmann-json): the <?xml?> declaration, comments, and elements with attributes,
// text and child elements, under <opencv_storage>. DOCTYPE, CDATA and processing instructions inside are
// refused. Matrices: <key type_id="opencv-matrix"><rows>, <cols>, <dt>, <data> (numbers separated by
// white space); a plain list: <key>numbers</key>. Other keys are ignored, as in YAML.
namespace xml
{
struct Node {
    std::string name, text;
    std::map<std::string, std::string> attrs;
    std::vector<Node> kids;
    int line = 0;
};

class Parser
{
  public:
    Parser(const std::string &t, const std::string &path) : t_(t), path_(path) {}
    Node document()
    {
        skip_misc(true);
        if (!at("<")) fail("expected the <opencv_storage> element");
        Node root = element(0);
        if (root.name != "opencv_storage")
            fail_at(root.line, "the root element is <" + root.name + ">, not <opencv_storage>");
        skip_misc(false);
        if (i_ < t_.size()) fail("text after </opencv_storage>");
        return root;
    }

  private:
    const std::string &t_;
    const std::string &path_;
    size_t i_ = 0;
    int line_ = 1;
    size_t nodes_ = 0;

    [[noreturn]] void fail_at(int line, const std::string &what) const
    {
        input_error(path_,
                    "line " + std::to_string(line) + ": " + what + " (only OpenCV FileStorage XML is read)");
    }
    [[noreturn]] void fail(const std::string &what) const { fail_at(line_, what); }
    bool at(const char *s) const { return t_.compare(i_, std::strlen(s), s) == 0; }
    void advance(size_t n)
    {
        for (size_t k = 0; k < n && i_ < t_.size(); k++, i_++)
            if (t_[i_] == '\n') line_++;
    }
    void skip_space()
    {
        while (i_ < t_.size() && (t_[i_] == ' ' || t_[i_] == '\t' || t_[i_] == '\r' || t_[i_] == '\n'))
            advance(1);
    }
    void skip_past(const char *end, const char *what)
    {
        const size_t e = t_.find(end, i_);
        if (e == std::string::npos) fail(std::string(what) + " is not closed");
        advance(e + std::strlen(end) - i_);
    }
    // white space, comments and (before the root only) the <?xml ...?> declaration
    void skip_misc(bool prolog)
    {
        for (;;) {
            skip_space();
            if (at("<!--"))
                skip_past("-->", "a comment");
            else if (prolog && at("<?xml"))
                skip_past("?>", "the <?xml ?> declaration");
            else if (at("<!") || at("<?"))
                fail("DOCTYPE, CDATA and processing instructions are not read");
            else
                return;
        }
    }
    std::string name()
    {
        const size_t a = i_;
        while (i_ < t_.size() && (std::isalnum(static_cast<unsigned char>(t_[i_])) || t_[i_] == '_' ||
                                  t_[i_] == '-' || t_[i_] == '.'))
            advance(1);
        if (i_ == a || !(std::isalpha(static_cast<unsigned char>(t_[a])) || t_[a] == '_'))
            fail("expected an element or attribute name");
        if (i_ - a > 256) fail("a name longer than 256 characters");
        return t_.substr(a, i_ - a);
    }
    // text up to the next '<', with the five predefined entities
    std::string text(char stop)
    {
        std::string out;
        while (i_ < t_.size() && t_[i_] != stop) {
            if (t_[i_] == '&') {
                static const std::pair<const char *, char> ent[] = {
                    {"&lt;", '<'}, {"&gt;", '>'}, {"&amp;", '&'}, {"&quot;", '"'}, {"&apos;", '\''}};
                bool found = false;
                for (const auto &e : ent)
                    if (at(e.first)) {
                        out += e.second;
                        advance(std::strlen(e.first));
                        found = true;
                        break;
                    }
                if (!found) fail("an entity other than &lt; &gt; &amp; &quot; &apos;");
                continue;
            }
            if (stop != '<' && t_[i_] == '<') fail("'<' in an attribute value");
            out += t_[i_];
            advance(1);
        }
        return out;
    }
    Node element(int depth)
    {
        if (depth > 16) fail("elements nested more than 16 deep");
        if (++nodes_ > 100000) fail("more than 100000 elements");
        Node n;
        n.line = line_;
        advance(1); // '<'
        n.name = name();
        for (;;) {
            skip_space();
            if (at("/>")) {
                advance(2);
                return n;
            }
            if (at(">")) {
                advance(1);
                break;
            }
            const std::string a = name();
            skip_space();
            if (!at("=")) fail("attribute " + a + " has no value");
            advance(1);
            skip_space();
            if (i_ >= t_.size() || (t_[i_] != '"' && t_[i_] != '\''))
                fail("attribute " + a + "'s value is not quoted");
            const char q = t_[i_];
            advance(1);
            std::string v = text(q);
            if (i_ >= t_.size()) fail("attribute " + a + "'s value is not closed");
            advance(1);
            if (!n.attrs.emplace(a, v).second) fail("attribute " + a + " appears twice");
        }
        for (;;) {
            n.text += text('<');
            if (i_ >= t_.size()) fail_at(n.line, "<" + n.name + "> is not closed");
            if (at("<!--")) {
                skip_past("-->", "a comment");
            } else if (at("</")) {
                advance(2);
                const std::string e = name();
                skip_space();
                if (!at(">")) fail("expected '>' after </" + e);
                advance(1);
                if (e != n.name)
                    fail("</" + e + "> closes <" + n.name + "> (opened on line " + std::to_string(n.line) +
                         ")");
                return n;
            } else if (at("<!") || at("<?")) {
                fail("DOCTYPE, CDATA and processing instructions are not read");
            } else {
                n.kids.push_back(element(depth + 1));
            }
        }
    }
};

bool blank(const std::string &s)
{
    return s.find_first_not_of(" \t\r\n") == std::string::npos;
}

// numbers separated by white space, at most max_elems
std::vector<double> numbers(const Node &n, const std::string &what, long max_elems, const std::string &path)
{
    if (!n.kids.empty()) input_error(path, what + " must hold numbers separated by spaces");
    std::vector<double> v;
    std::istringstream in(n.text);
    for (std::string tok; in >> tok;) {
        if (!is_number(tok)) input_error(path, what + ": '" + tok.substr(0, 32) + "' is not a number");
        if (long(v.size()) >= max_elems)
            input_error(path, what + " has more than " + std::to_string(max_elems) + " elements");
        v.push_back(std::strtod(tok.c_str(), nullptr));
    }
    return v;
}

const Node *child(const Node &n, const char *name)
{
    for (const auto &k : n.kids)
        if (k.name == name) return &k;
    return nullptr;
}

long integer(const Node *n, const std::string &what, const std::string &path)
{
    if (!n || !n->kids.empty()) input_error(path, what + " must be an integer");
    std::string t = n->text;
    const size_t a = t.find_first_not_of(" \t\r\n"), b = t.find_last_not_of(" \t\r\n");
    t = a == std::string::npos ? "" : t.substr(a, b - a + 1);
    if (t.empty() || t.size() > 9 || t.find_first_not_of("-0123456789") != std::string::npos ||
        t.find('-', 1) != std::string::npos || t == "-")
        input_error(path, what + " must be an integer");
    return std::stol(t);
}

cv::Mat matrix(const Node &root, const char *key, long max_elems, const std::string &path)
{
    const Node *n = child(root, key);
    if (!n) return {};
    const std::string k = key;
    const auto type = n->attrs.find("type_id");
    if (type == n->attrs.end()) { // a plain list
        const std::vector<double> v = numbers(*n, k, max_elems, path);
        if (v.empty()) return {};
        cv::Mat m(1, int(v.size()), CV_64F);
        for (size_t i = 0; i < v.size(); i++) m.at<double>(0, int(i)) = v[i];
        return m;
    }
    if (type->second != "opencv-matrix")
        input_error(path, k + ": type_id must be opencv-matrix, not '" + type->second.substr(0, 32) + "'");
    const long rr = integer(child(*n, "rows"), k + ": rows", path),
               cc = integer(child(*n, "cols"), k + ": cols", path);
    if (rr < 0 || cc < 0 || rr * cc > max_elems)
        input_error(path, k + " is " + std::to_string(rr) + "x" + std::to_string(cc) + ", at most " +
                              std::to_string(max_elems) + " elements");
    const Node *dt = child(*n, "dt");
    std::string d = dt && dt->kids.empty() ? dt->text : "";
    d.erase(std::remove_if(d.begin(), d.end(),
                           [](char c) { return std::isspace(static_cast<unsigned char>(c)); }),
            d.end());
    if (d != "d" && d != "f") input_error(path, k + ": dt must be d or f (an integer type clips the values)");
    const Node *data = child(*n, "data");
    if (!data) input_error(path, k + ": no data");
    const std::vector<double> v = numbers(*data, k + ": data", max_elems, path);
    if (long(v.size()) != rr * cc)
        input_error(path, k + ": data has " + std::to_string(v.size()) + " values, rows x cols is " +
                              std::to_string(rr * cc));
    if (rr * cc == 0) return {};
    cv::Mat m(int(rr), int(cc), CV_64F);
    for (size_t i = 0; i < v.size(); i++) m.at<double>(int(i / size_t(cc)), int(i % size_t(cc))) = v[i];
    return m;
}
} // namespace xml

RawCamera raw_camera_xml(const std::string &text, const std::string &path)
{
    const xml::Node root = xml::Parser(text, path).document();
    std::map<std::string, int> seen;
    for (const auto &k : root.kids) {
        const auto [it, fresh] = seen.emplace(k.name, k.line);
        if (!fresh)
            input_error(path, "line " + std::to_string(k.line) + ": " + k.name +
                                  " appears twice (first on line " + std::to_string(it->second) + ")");
    }
    RawCamera r;
    r.K = xml::matrix(root, "camera_matrix", 9, path);
    r.D = xml::matrix(root, "distortion_coefficients", 14, path);
    auto size_of = [&](const char *key) {
        const xml::Node *n = xml::child(root, key);
        if (!n) return 0;
        return check_image_size(xml::integer(n, key, path), key, path);
    };
    r.width = size_of("image_width");
    r.height = size_of("image_height");
    return r;
}

} // namespace ballcal
