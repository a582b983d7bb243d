// A lab keystore for DDS Security (CONTRACT.md "Security"; docs/security.md): an identity
// CA and a permissions CA (ECDSA P-256, made with Debian's openssl), the lab's signed
// governance, and per identity a certificate, its private key (mode 0600) and signed
// permissions for one role. Fast DDS 2.9's builtin plugins (PKI-DH, Access-Permissions,
// AES-GCM-GMAC) read these files; load_identity() checks them first so a participant that
// cannot authenticate says why, naming the file and the rule.
//
// Layout of DIR:
//   lab.json                         {"lab", "protection", "created"}
//   ca/identity_ca.pem  .key         ca/permissions_ca.pem  .key
//   ca/crl.pem                       identity CA's revocation list (read by every participant)
//   ca/openssl.cnf, index.txt, crlnumber   the openssl ca database behind the CRL
//   governance.xml  governance.p7s   (S/MIME, signed by the permissions CA)
//   identities/NAME/cert.pem key.pem permissions.xml permissions.p7s identity.json
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace modalab::services::security {

// The domains the governance and every grant cover: 0..230. DDS allows 0..232 on UDP, but
// Cyclone DDS's access-control parser refuses ids above 230 (and Fast DDS 2.9.1 reads an
// id_range without <max> as its <min> alone), so a keystore both can read stops there.
constexpr int kMaxSecuredDomain = 230;

// What an identity may do on the lab's topics (CONTRACT.md "Security").
enum class Role { kAcquire, kIngest, kAnalysis, kOperator, kViewer };
const char* to_string(Role role);  // "acquire", "ingest", "analysis", "operator", "viewer"
// Throws std::invalid_argument naming the text and the roles.
Role role_from_string(const std::string& text);

struct KeystoreOptions {
  std::string lab = "lab";             // O= of every certificate: letters, digits, . _ - and spaces
  int days = 365;                      // validity of the certificates, permissions and CRL
  std::string protection = "encrypt";  // topic data and metadata: "encrypt" or "sign"
  void validate() const;               // throws std::invalid_argument naming the field
};

// The identities `init` makes besides the CAs: the default services and an operator.
struct DefaultIdentity {
  const char* name;
  Role role;
};
const std::vector<DefaultIdentity>& default_identities();

// Creates the keystore in `dir` (created; must not already hold one) with the
// default identities. Throws std::invalid_argument for bad options or an existing
// keystore, std::runtime_error when openssl fails (its output in the message).
void init_keystore(const std::filesystem::path& dir, const KeystoreOptions& options);

// A certificate and signed permissions for `name` with `role`, confined to `partitions`
// when given (else every partition). Replaces an identity of that name. days 0: the
// keystore's. Throws std::invalid_argument (no keystore, a bad name) or std::runtime_error.
void add_identity(const std::filesystem::path& dir, const std::string& name, Role role,
                  const std::vector<std::string>& partitions, int days = 0);

// Revokes `name`'s certificate and re-issues the CRL; takes effect when each participant
// next starts. Throws std::invalid_argument for an unknown name.
void revoke_identity(const std::filesystem::path& dir, const std::string& name);

struct IdentityInfo {
  std::string name, role, subject;      // subject as Fast DDS compares it: "CN=name,O=lab"
  std::vector<std::string> partitions;  // empty: every partition
  std::string not_after;                // certificate expiry, UTC "YYYY-MM-DD HH:MM:SS"
  bool revoked = false, expired = false;
};
std::vector<IdentityInfo> list_identities(const std::filesystem::path& dir);

// What a participant needs to join a secured lab, checked.
struct ParticipantIdentity {
  std::string name, role, subject, lab;
  std::vector<std::string> partitions;
  std::filesystem::path identity_ca, certificate, private_key, crl, permissions_ca, governance,
      permissions;
};

// Loads `name` from the keystore `dir` and checks what Fast DDS would otherwise refuse
// silently: every file present; the certificate issued by this keystore's identity CA
// (not another lab's), within its validity, not revoked, its key matching it; governance
// and permissions signed by this keystore's permissions CA. Throws std::invalid_argument
// naming the file and the rule ("keystore/identities/alice/cert.pem: the certificate
// expired on 2026-01-01 00:00:00 UTC").
ParticipantIdentity load_identity(const std::filesystem::path& dir, const std::string& name);

// The participant properties of the builtin security plugins for `id` (name, value).
std::vector<std::pair<std::string, std::string>> participant_properties(
    const ParticipantIdentity& id);

// The topics `role` may publish and subscribe, as permission expressions (fnmatch).
struct TopicGrant {
  std::vector<std::string> publish, subscribe;
};
TopicGrant topic_grant(Role role);

}  // namespace modalab::services::security
