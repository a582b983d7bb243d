// The lab keystore: made with the openssl command (Debian's, as a lab would), checked with
// libcrypto before Fast DDS reads it. Notes on what Fast DDS 2.9.1 expects (read in its
// PKIDH.cpp, Permissions.cpp, PermissionsParser.cpp): subjects compared as RFC 2253 strings
// RDN by RDN ("CN=name,O=lab"); S/MIME signed with -text (PKCS7_TEXT); the permissions CA
// needs digitalSignature; grant dates in the host's local time; a publish/subscribe rule
// without <partitions> allows the default partition only; an expired CRL fails everyone;
// whole-message (RTPS) protection crashes 2.9.1's statistics (see governance_xml).
#include "services/common/keystore.h"

#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/pkcs7.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <stdexcept>

namespace modalab::services::security {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

void check_name(const std::string& what, const std::string& value, bool spaces) {
  static const std::regex plain("[A-Za-z0-9._-]{1,64}"),
      with_spaces("[A-Za-z0-9._-]([A-Za-z0-9 ._-]{0,62}[A-Za-z0-9._-])?");
  // RFC 2253 escaping (',' '+' '=' ...) would break Fast DDS's subject comparison.
  if (!std::regex_match(value, spaces ? with_spaces : plain))
    throw std::invalid_argument(what + " '" + value +
                                "' must be 1-64 letters, digits, '.', '_' or '-'" +
                                (spaces ? " (spaces inside allowed)" : ""));
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::invalid_argument(p.string() + ": cannot read it");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_file(const fs::path& p, const std::string& text, mode_t mode = 0644) {
  {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error(p.string() + ": cannot write it");
    out << text;
  }
  ::chmod(p.c_str(), mode);
}

// Runs `openssl args...`; throws std::runtime_error with its output when it fails.
std::string openssl(const std::vector<std::string>& args) {
  char tmpl[] = "/tmp/modalab-openssl-XXXXXX";
  const int fd = ::mkstemp(tmpl);
  if (fd < 0) throw std::runtime_error("openssl: cannot make a temporary file");
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("openssl: fork failed");
  if (pid == 0) {
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<char*> argv{const_cast<char*>("openssl")};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execvp("openssl", argv.data());
    std::_Exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(fd);
  const std::string out = read_file(tmpl);
  ::unlink(tmpl);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::string cmd = "openssl";
    for (const auto& a : args) cmd += " " + a;
    throw std::runtime_error(
        cmd + " failed" +
        (WIFEXITED(status) && WEXITSTATUS(status) == 127 ? " (is openssl installed?)" : "") + ": " +
        out);
  }
  return out;
}

std::string openssl_cnf(const fs::path& dir, int days) {
  std::ostringstream c;
  c << "# made by modalab security init\n"
       "[ req ]\ndistinguished_name = req_dn\nprompt = no\nstring_mask = utf8only\n[ req_dn ]\nO = "
       "placeholder\n\n"
       "[ identity_ca_ext ]\nbasicConstraints = critical, CA:true, pathlen:0\n"
       "keyUsage = critical, keyCertSign, cRLSign\nsubjectKeyIdentifier = "
       "hash\nauthorityKeyIdentifier = keyid:always\n\n"
       "# The permissions CA signs the S/MIME documents itself: PKCS7_verify wants "
       "digitalSignature.\n"
       "[ permissions_ca_ext ]\nbasicConstraints = critical, CA:true, pathlen:0\n"
       "keyUsage = critical, keyCertSign, cRLSign, digitalSignature\nsubjectKeyIdentifier = hash\n"
       "authorityKeyIdentifier = keyid:always\n\n"
       "[ identity_ext ]\nbasicConstraints = critical, CA:false\nkeyUsage = critical, "
       "digitalSignature\n"
       "subjectKeyIdentifier = hash\nauthorityKeyIdentifier = keyid, issuer\n\n"
       "[ ca ]\ndefault_ca = identity_ca\n[ identity_ca ]\n"
    << "dir = " << (dir / "ca").string() << "\n"
    << "database = $dir/index.txt\ncrlnumber = $dir/crlnumber\nnew_certs_dir = $dir\n"
       "certificate = $dir/identity_ca.pem\nprivate_key = $dir/identity_ca.key\ndefault_md = "
       "sha256\n"
    << "default_crl_days = " << days
    << "\nunique_subject = no\ncrl_extensions = crl_ext\n"
       "[ crl_ext ]\nauthorityKeyIdentifier = keyid:always\n";
  return c.str();
}

void gen_key(const fs::path& p) {
  openssl({"genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-pkeyopt",
           "ec_param_enc:named_curve", "-out", p.string()});
  ::chmod(p.c_str(), 0600);
}

std::string serial() {
  std::string hex = openssl({"rand", "-hex", "15"});
  while (!hex.empty() && (hex.back() == '\n' || hex.back() == '\r')) hex.pop_back();
  return "0x" + hex;
}

// Local time as Fast DDS's permissions parser reads it (std::get_time "%Y-%m-%dT%T").
std::string local_time(std::time_t t) {
  std::tm tm{};
  ::localtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  return buf;
}

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '&')
      o += "&amp;";
    else if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else
      o += c;
  }
  return o;
}

std::string governance_xml(const std::string& protection) {
  const std::string kind = protection == "sign" ? "SIGN" : "ENCRYPT";
  std::ostringstream x;
  x << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
       "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" "
       "xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-Security/20170801/"
       "omg_shared_ca_governance.xsd\">\n"
       "  <domain_access_rules>\n    <domain_rule>\n"
       "      <domains><id_range><min>0</min><max>"
    << kMaxSecuredDomain
    << "</max></id_range></domains>\n"
       "      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>\n"
       "      <enable_join_access_control>true</enable_join_access_control>\n"
    << "      <discovery_protection_kind>" << kind << "</discovery_protection_kind>\n"
    << "      <liveliness_protection_kind>" << kind
    << "</liveliness_protection_kind>\n"
    // Not the whole RTPS message: Fast DDS 2.9.1 appends its statistics submessage after
    // encrypting a full message and aborts (RTPSStatisticsMessages.hpp:100, "msg->max_size
    // >= msg->length + statistics_submessage_length"; its own TODO in RTPSMessageGroup.cpp:
    // "Control message size if it will be encrypted"), seen streaming 402 blocks with 256
    // in flight. Every submessage (metadata) and payload (data) is protected instead.
    << "      <rtps_protection_kind>NONE</rtps_protection_kind>\n"
    << "      <topic_access_rules>\n        <topic_rule>\n          "
       "<topic_expression>*</topic_expression>\n"
       "          <enable_discovery_protection>true</enable_discovery_protection>\n"
       "          <enable_liveliness_protection>true</enable_liveliness_protection>\n"
       "          <enable_read_access_control>true</enable_read_access_control>\n"
       "          <enable_write_access_control>true</enable_write_access_control>\n"
    << "          <metadata_protection_kind>" << kind
    << "</metadata_protection_kind>\n"
    // sign: the submessage GMAC (metadata) already covers each DATA's payload; payload
    // SIGN itself fails in Fast DDS 2.9.1 ("Error decoding encoded payload" at every
    // reader, nothing delivered: seen with bench/ingest_throughput.sh --protection sign).
    << "          <data_protection_kind>" << (protection == "sign" ? "NONE" : kind)
    << "</data_protection_kind>\n"
    << "        </topic_rule>\n      </topic_access_rules>\n    </domain_rule>\n  "
       "</domain_access_rules>\n</dds>\n";
  return x.str();
}

std::string permissions_xml(const std::string& name, const std::string& subject, Role role,
                            const std::vector<std::string>& partitions, int days) {
  const TopicGrant g = topic_grant(role);
  const std::time_t now = std::time(nullptr);
  auto block = [&](const char* element, const std::vector<std::string>& topics) {
    std::ostringstream b;
    if (topics.empty()) return std::string();
    b << "        <" << element << ">\n          <topics>\n";
    for (const auto& t : topics) b << "            <topic>" << xml_escape(t) << "</topic>\n";
    b << "          </topics>\n          <partitions>\n";
    if (partitions.empty()) {
      b << "            <partition></partition>\n            <partition>*</partition>\n";
    } else {
      for (const auto& p : partitions)
        b << "            <partition>" << xml_escape(p) << "</partition>\n";
    }
    b << "          </partitions>\n        </" << element << ">\n";
    return b.str();
  };
  std::ostringstream x;
  x << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
       "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" "
       "xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-Security/20170801/"
       "omg_shared_ca_permissions.xsd\">\n"
       "  <permissions>\n"
    << "    <grant name=\"" << xml_escape(name) << "_" << to_string(role) << "\">\n"
    << "      <subject_name>" << xml_escape(subject)
    << "</subject_name>\n"
    // A day back: the dates are read as local time, and a grant not yet valid is skipped.
    << "      <validity>\n        <not_before>" << local_time(now - 86400) << "</not_before>\n"
    << "        <not_after>" << local_time(now + std::time_t(days) * 86400)
    << "</not_after>\n      </validity>\n"
    << "      <allow_rule>\n        <domains><id_range><min>0</min><max>" << kMaxSecuredDomain
    << "</max></id_range></domains>\n"
    << block("publish", g.publish) << block("subscribe", g.subscribe)
    << "      </allow_rule>\n      <default>DENY</default>\n    </grant>\n  "
       "</permissions>\n</dds>\n";
  return x.str();
}

void smime_sign(const fs::path& dir, const fs::path& in, const fs::path& out) {
  openssl({"smime", "-sign", "-text", "-md", "sha256", "-in", in.string(), "-out", out.string(),
           "-signer", (dir / "ca/permissions_ca.pem").string(), "-inkey",
           (dir / "ca/permissions_ca.key").string()});
}

void gencrl(const fs::path& dir) {
  openssl({"ca", "-config", (dir / "ca/openssl.cnf").string(), "-gencrl", "-out",
           (dir / "ca/crl.pem").string()});
}

json lab_json(const fs::path& dir) {
  const fs::path f = dir / "lab.json";
  if (!fs::exists(f))
    throw std::invalid_argument(
        dir.string() +
        " is not a modalab keystore (no lab.json; make one with modalab security init)");
  json j = json::parse(read_file(f), nullptr, false);
  if (j.is_discarded() || !j.contains("lab"))
    throw std::invalid_argument(f.string() + ": not a keystore description");
  return j;
}

// ---- libcrypto checks ---------------------------------------------------------------------

struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct KeyFree {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};
struct BioFree {
  void operator()(BIO* b) const { BIO_free(b); }
};
struct StoreFree {
  void operator()(X509_STORE* s) const { X509_STORE_free(s); }
};
struct CtxFree {
  void operator()(X509_STORE_CTX* c) const { X509_STORE_CTX_free(c); }
};
struct CrlFree {
  void operator()(X509_CRL* c) const { X509_CRL_free(c); }
};
struct P7Free {
  void operator()(PKCS7* p) const { PKCS7_free(p); }
};
using X509Ptr = std::unique_ptr<X509, X509Free>;

std::string openssl_error() {
  const unsigned long e = ERR_get_error();
  if (!e) return "";
  char buf[256];
  ERR_error_string_n(e, buf, sizeof buf);
  ERR_clear_error();
  return buf;
}

void must_exist(const fs::path& p, const std::string& what) {
  if (!fs::exists(p)) throw std::invalid_argument(p.string() + ": missing (" + what + ")");
}

X509Ptr read_cert(const fs::path& p) {
  std::unique_ptr<BIO, BioFree> b(BIO_new_file(p.c_str(), "r"));
  if (!b) throw std::invalid_argument(p.string() + ": cannot read it");
  X509Ptr x(PEM_read_bio_X509(b.get(), nullptr, nullptr, nullptr));
  if (!x)
    throw std::invalid_argument(p.string() + ": not a PEM certificate (" + openssl_error() + ")");
  return x;
}

std::string asn1_time(const ASN1_TIME* t) {
  std::tm tm{};
  if (!ASN1_TIME_to_tm(t, &tm)) return "?";
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S", &tm);
  return buf;
}

std::string rfc2253(X509_NAME* name) {
  std::unique_ptr<BIO, BioFree> b(BIO_new(BIO_s_mem()));
  X509_NAME_print_ex(b.get(), name, 0, XN_FLAG_RFC2253 & ~ASN1_STRFLGS_ESC_MSB);
  char* data = nullptr;
  const long n = BIO_get_mem_data(b.get(), &data);
  return std::string(data, size_t(n));
}

// Verifies an S/MIME document as Fast DDS does (PKCS7_TEXT against the permissions CA).
void verify_smime(const fs::path& file, X509* permissions_ca, const std::string& what) {
  std::unique_ptr<BIO, BioFree> in(BIO_new_file(file.c_str(), "r"));
  if (!in) throw std::invalid_argument(file.string() + ": cannot read it (" + what + ")");
  BIO* content = nullptr;
  std::unique_ptr<PKCS7, P7Free> p7(SMIME_read_PKCS7(in.get(), &content));
  std::unique_ptr<BIO, BioFree> content_owner(content);
  if (!p7)
    throw std::invalid_argument(file.string() + ": not an S/MIME signed document (" + what + ")");
  std::unique_ptr<X509_STORE, StoreFree> store(X509_STORE_new());
  X509_STORE_add_cert(store.get(), permissions_ca);
  std::unique_ptr<BIO, BioFree> out(BIO_new(BIO_s_null()));
  if (PKCS7_verify(p7.get(), nullptr, store.get(), content, out.get(), PKCS7_TEXT) != 1)
    throw std::invalid_argument(file.string() +
                                ": its signature does not verify against this keystore's "
                                "permissions CA (" +
                                what + "; " + openssl_error() + ")");
}

}  // namespace

const char* to_string(Role r) {
  switch (r) {
    case Role::kAcquire:
      return "acquire";
    case Role::kIngest:
      return "ingest";
    case Role::kAnalysis:
      return "analysis";
    case Role::kOperator:
      return "operator";
    case Role::kViewer:
      return "viewer";
  }
  return "?";
}

Role role_from_string(const std::string& t) {
  for (Role r : {Role::kAcquire, Role::kIngest, Role::kAnalysis, Role::kOperator, Role::kViewer})
    if (t == to_string(r)) return r;
  throw std::invalid_argument("role '" + t +
                              "' is not acquire, ingest, analysis, operator or viewer");
}

void KeystoreOptions::validate() const {
  check_name("--lab", lab, true);
  if (days < 1 || days > 36500)
    throw std::invalid_argument("--days " + std::to_string(days) + " is not 1..36500");
  if (protection != "encrypt" && protection != "sign")
    throw std::invalid_argument("--protection '" + protection + "' is not encrypt or sign");
}

const std::vector<DefaultIdentity>& default_identities() {
  static const std::vector<DefaultIdentity> ids{
      {"ingestd", Role::kIngest},   {"modald", Role::kAnalysis}, {"synthd", Role::kAnalysis},
      {"reduced", Role::kAnalysis}, {"servod", Role::kAnalysis}, {"operator", Role::kOperator}};
  return ids;
}

TopicGrant topic_grant(Role role) {
  const std::string status = "modalab/status";
  const std::vector<std::string> analysis = {"modal", "synth", "reduce", "servo"};
  TopicGrant g;
  auto replies_of = [](const std::string& s, std::vector<std::string>& into) {
    for (const char* t : {"progress", "reply", "data"}) into.push_back("modalab/" + s + "/" + t);
  };
  switch (role) {
    case Role::kAcquire:
      g.publish = {"modalab/runs", "modalab/channels", "modalab/samples", status};
      g.subscribe = {"modalab/acks", status};
      break;
    case Role::kIngest:
      g.publish = {"modalab/acks", status};
      replies_of("ingest", g.publish);
      g.subscribe = {"modalab/runs", "modalab/channels", "modalab/samples",
                     "modalab/ingest/request", status};
      break;
    case Role::kAnalysis:
      // Serves its own requests; fetches stored runs from the ingest service.
      g.publish = {status, "modalab/ingest/request"};
      for (const auto& s : analysis) replies_of(s, g.publish);
      g.subscribe = {status, "modalab/runs", "modalab/channels"};
      for (const auto& s : analysis) g.subscribe.push_back("modalab/" + s + "/request");
      // The instances of one service agree who serves each request (rpc.h ServeMode).
      for (const auto& s : analysis) {
        g.publish.push_back("modalab/" + s + "/claims");
        g.subscribe.push_back("modalab/" + s + "/claims");
      }
      replies_of("ingest", g.subscribe);
      break;
    case Role::kOperator:
      g.publish = {status, "modalab/*/request"};
      g.subscribe = {"modalab/*"};
      break;
    case Role::kViewer:
      // Lists runs, exports them and reads results; no samples, no analysis requests.
      g.publish = {status, "modalab/ingest/request"};
      g.subscribe = {"modalab/*"};
      break;
  }
  return g;
}

void init_keystore(const fs::path& dir_in, const KeystoreOptions& o) {
  o.validate();
  if (fs::exists(dir_in / "lab.json"))
    throw std::invalid_argument(dir_in.string() + " already holds a keystore");
  fs::create_directories(dir_in / "ca");
  fs::create_directories(dir_in / "identities");
  const fs::path dir = fs::absolute(dir_in);
  ::chmod(dir.c_str(), 0700);
  write_file(dir / "ca/openssl.cnf", openssl_cnf(dir, o.days));
  write_file(dir / "ca/index.txt", "");
  write_file(dir / "ca/crlnumber", "01\n");
  const std::string cnf = (dir / "ca/openssl.cnf").string(),
                    days = std::to_string(std::max(o.days, 3650));
  for (const auto& [file, cn, ext] :
       {std::tuple{"identity_ca", " Identity CA", "identity_ca_ext"},
        std::tuple{"permissions_ca", " Permissions CA", "permissions_ca_ext"}}) {
    gen_key(dir / "ca" / (std::string(file) + ".key"));
    openssl({"req", "-new", "-x509", "-config", cnf, "-key",
             (dir / "ca" / (std::string(file) + ".key")).string(), "-sha256", "-days", days,
             "-set_serial", serial(), "-subj", "/O=" + o.lab + "/CN=" + o.lab + cn, "-extensions",
             ext, "-out", (dir / "ca" / (std::string(file) + ".pem")).string()});
  }
  write_file(dir / "governance.xml", governance_xml(o.protection));
  smime_sign(dir, dir / "governance.xml", dir / "governance.p7s");
  gencrl(dir);
  char created[32];
  const std::time_t now = std::time(nullptr);
  std::strftime(created, sizeof created, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  write_file(
      dir / "lab.json",
      json{{"lab", o.lab}, {"protection", o.protection}, {"days", o.days}, {"created", created}}
              .dump(2) +
          "\n");
  for (const auto& d : default_identities()) add_identity(dir, d.name, d.role, {}, o.days);
}

void add_identity(const fs::path& dir_in, const std::string& name, Role role,
                  const std::vector<std::string>& partitions, int days) {
  const fs::path dir = fs::absolute(dir_in);
  const json lab = lab_json(dir);
  check_name("identity name", name, false);
  for (const auto& p : partitions)
    if (p.empty() || p.find_first_of("<>&;") != std::string::npos)
      throw std::invalid_argument("--partition '" + p + "' must be non-empty, without < > & ;");
  if (days == 0) days = lab.value("days", 365);
  if (days < 1) throw std::invalid_argument("--days must be >= 1");
  const fs::path id = dir / "identities" / name;
  fs::create_directories(id);
  const std::string cnf = (dir / "ca/openssl.cnf").string();
  gen_key(id / "key.pem");
  openssl({"req", "-new", "-config", cnf, "-key", (id / "key.pem").string(), "-subj",
           "/O=" + lab["lab"].get<std::string>() + "/CN=" + name, "-out",
           (id / "request.csr").string()});
  openssl({"x509", "-req", "-in", (id / "request.csr").string(), "-CA",
           (dir / "ca/identity_ca.pem").string(), "-CAkey", (dir / "ca/identity_ca.key").string(),
           "-set_serial", serial(), "-days", std::to_string(days), "-sha256", "-extfile", cnf,
           "-extensions", "identity_ext", "-out", (id / "cert.pem").string()});
  fs::remove(id / "request.csr");
  const std::string subject = rfc2253(X509_get_subject_name(read_cert(id / "cert.pem").get()));
  write_file(id / "permissions.xml", permissions_xml(name, subject, role, partitions, days));
  smime_sign(dir, id / "permissions.xml", id / "permissions.p7s");
  write_file(id / "identity.json", json{{"name", name},
                                        {"role", to_string(role)},
                                        {"subject", subject},
                                        {"partitions", partitions}}
                                           .dump(2) +
                                       "\n");
}

void revoke_identity(const fs::path& dir_in, const std::string& name) {
  const fs::path dir = fs::absolute(dir_in);
  lab_json(dir);
  const fs::path cert = dir / "identities" / name / "cert.pem";
  if (!fs::exists(cert))
    throw std::invalid_argument("no identity '" + name + "' in the keystore " + dir.string());
  openssl({"ca", "-config", (dir / "ca/openssl.cnf").string(), "-revoke", cert.string(),
           "-crl_reason", "keyCompromise"});
  gencrl(dir);
}

std::vector<IdentityInfo> list_identities(const fs::path& dir_in) {
  const fs::path dir = fs::absolute(dir_in);
  lab_json(dir);
  // Revoked serials from the CRL.
  std::vector<std::string> revoked;
  {
    std::unique_ptr<BIO, BioFree> b(BIO_new_file((dir / "ca/crl.pem").c_str(), "r"));
    std::unique_ptr<X509_CRL, CrlFree> crl(
        b ? PEM_read_bio_X509_CRL(b.get(), nullptr, nullptr, nullptr) : nullptr);
    if (crl) {
      STACK_OF(X509_REVOKED)* rs = X509_CRL_get_REVOKED(crl.get());
      for (int i = 0; i < sk_X509_REVOKED_num(rs); ++i) {
        const ASN1_INTEGER* s = X509_REVOKED_get0_serialNumber(sk_X509_REVOKED_value(rs, i));
        BIGNUM* bn = ASN1_INTEGER_to_BN(s, nullptr);
        char* hex = BN_bn2hex(bn);
        revoked.emplace_back(hex);
        OPENSSL_free(hex);
        BN_free(bn);
      }
    }
  }
  std::vector<IdentityInfo> out;
  if (!fs::exists(dir / "identities")) return out;
  std::vector<fs::path> ids;
  for (const auto& e : fs::directory_iterator(dir / "identities"))
    if (e.is_directory()) ids.push_back(e.path());
  std::sort(ids.begin(), ids.end());
  for (const fs::path& id : ids) {
    IdentityInfo info;
    info.name = id.filename().string();
    const json j = json::parse(read_file(id / "identity.json"), nullptr, false);
    if (!j.is_discarded()) {
      info.role = j.value("role", "");
      info.subject = j.value("subject", "");
      info.partitions = j.value("partitions", std::vector<std::string>{});
    }
    if (fs::exists(id / "cert.pem")) {
      X509Ptr x = read_cert(id / "cert.pem");
      info.not_after = asn1_time(X509_get0_notAfter(x.get()));
      info.expired = X509_cmp_current_time(X509_get0_notAfter(x.get())) < 0;
      BIGNUM* bn = ASN1_INTEGER_to_BN(X509_get0_serialNumber(x.get()), nullptr);
      char* hex = BN_bn2hex(bn);
      info.revoked = std::find(revoked.begin(), revoked.end(), std::string(hex)) != revoked.end();
      OPENSSL_free(hex);
      BN_free(bn);
    }
    out.push_back(info);
  }
  return out;
}

ParticipantIdentity load_identity(const fs::path& dir_in, const std::string& name) {
  const fs::path dir = fs::absolute(dir_in);
  const json lab = lab_json(dir);
  ParticipantIdentity p;
  p.name = name;
  p.lab = lab["lab"].get<std::string>();
  const fs::path id = dir / "identities" / name;
  if (!fs::exists(id))
    throw std::invalid_argument("no identity '" + name + "' in the keystore " + dir.string() +
                                " (modalab security list " + dir_in.string() + " shows them)");
  p.identity_ca = dir / "ca/identity_ca.pem";
  p.permissions_ca = dir / "ca/permissions_ca.pem";
  p.crl = dir / "ca/crl.pem";
  p.governance = dir / "governance.p7s";
  p.certificate = id / "cert.pem";
  p.private_key = id / "key.pem";
  p.permissions = id / "permissions.p7s";
  must_exist(p.identity_ca, "the lab's identity CA");
  must_exist(p.permissions_ca, "the lab's permissions CA");
  must_exist(p.crl, "the identity CA's revocation list");
  must_exist(p.governance, "the lab's signed governance");
  must_exist(p.certificate, "the identity's certificate");
  must_exist(p.private_key, "the identity's private key");
  must_exist(p.permissions, "the identity's signed permissions");
  const json info = json::parse(read_file(id / "identity.json"), nullptr, false);
  if (!info.is_discarded()) {
    p.role = info.value("role", "");
    p.partitions = info.value("partitions", std::vector<std::string>{});
  }

  X509Ptr ca = read_cert(p.identity_ca), cert = read_cert(p.certificate),
          perm_ca = read_cert(p.permissions_ca);
  p.subject = rfc2253(X509_get_subject_name(cert.get()));
  if (X509_cmp_current_time(X509_get0_notAfter(cert.get())) < 0)
    throw std::invalid_argument(p.certificate.string() + ": the certificate of " + name +
                                " expired on " + asn1_time(X509_get0_notAfter(cert.get())) +
                                " UTC (modalab security add renews it)");
  if (X509_cmp_current_time(X509_get0_notBefore(cert.get())) > 0)
    throw std::invalid_argument(
        p.certificate.string() + ": the certificate of " + name + " is not valid before " +
        asn1_time(X509_get0_notBefore(cert.get())) + " UTC (check this host's clock)");
  {
    std::unique_ptr<BIO, BioFree> b(BIO_new_file(p.private_key.c_str(), "r"));
    std::unique_ptr<EVP_PKEY, KeyFree> key(
        b ? PEM_read_bio_PrivateKey(b.get(), nullptr, nullptr, nullptr) : nullptr);
    if (!key)
      throw std::invalid_argument(p.private_key.string() + ": not a readable PEM private key");
    if (X509_check_private_key(cert.get(), key.get()) != 1)
      throw std::invalid_argument(p.private_key.string() +
                                  ": the key does not match the certificate " +
                                  p.certificate.string());
  }
  // Issued by this keystore's identity CA, not revoked (the CRL every participant reads).
  {
    std::unique_ptr<X509_STORE, StoreFree> store(X509_STORE_new());
    X509_STORE_add_cert(store.get(), ca.get());
    std::unique_ptr<BIO, BioFree> b(BIO_new_file(p.crl.c_str(), "r"));
    std::unique_ptr<X509_CRL, CrlFree> crl(
        b ? PEM_read_bio_X509_CRL(b.get(), nullptr, nullptr, nullptr) : nullptr);
    if (!crl) throw std::invalid_argument(p.crl.string() + ": not a PEM revocation list");
    X509_STORE_add_crl(store.get(), crl.get());
    X509_STORE_set_flags(store.get(), X509_V_FLAG_CRL_CHECK);
    std::unique_ptr<X509_STORE_CTX, CtxFree> ctx(X509_STORE_CTX_new());
    X509_STORE_CTX_init(ctx.get(), store.get(), cert.get(), nullptr);
    if (X509_verify_cert(ctx.get()) != 1) {
      const int err = X509_STORE_CTX_get_error(ctx.get());
      std::string why = X509_verify_cert_error_string(err);
      if (err == X509_V_ERR_UNABLE_TO_GET_ISSUER_CERT_LOCALLY ||
          err == X509_V_ERR_CERT_SIGNATURE_FAILURE)
        why = "it was not issued by this keystore's identity CA (" +
              rfc2253(X509_get_subject_name(ca.get())) + "; issuer " +
              rfc2253(X509_get_issuer_name(cert.get())) + "): a keystore of another lab?";
      else if (err == X509_V_ERR_CERT_REVOKED)
        why = "the identity " + name + " is revoked (" + p.crl.string() + ")";
      else if (err == X509_V_ERR_CRL_HAS_EXPIRED)
        why = "the revocation list " + p.crl.string() +
              " has expired: every identity fails until it is re-issued "
              "(modalab security revoke or init)";
      throw std::invalid_argument(p.certificate.string() + ": " + why);
    }
  }
  verify_smime(p.governance, perm_ca.get(), "the lab's governance");
  verify_smime(p.permissions, perm_ca.get(), "the permissions of " + name);
  return p;
}

std::vector<std::pair<std::string, std::string>> participant_properties(
    const ParticipantIdentity& id) {
  auto uri = [](const fs::path& p) { return "file://" + fs::absolute(p).string(); };
  return {{"dds.sec.auth.plugin", "builtin.PKI-DH"},
          {"dds.sec.auth.builtin.PKI-DH.identity_ca", uri(id.identity_ca)},
          {"dds.sec.auth.builtin.PKI-DH.identity_certificate", uri(id.certificate)},
          {"dds.sec.auth.builtin.PKI-DH.identity_crl", uri(id.crl)},
          {"dds.sec.auth.builtin.PKI-DH.private_key", uri(id.private_key)},
          {"dds.sec.access.plugin", "builtin.Access-Permissions"},
          {"dds.sec.access.builtin.Access-Permissions.permissions_ca", uri(id.permissions_ca)},
          {"dds.sec.access.builtin.Access-Permissions.governance", uri(id.governance)},
          {"dds.sec.access.builtin.Access-Permissions.permissions", uri(id.permissions)},
          {"dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC"}};
}

}  // namespace modalab::services::security
