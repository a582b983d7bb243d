// modalab security init|add|revoke|list: the lab keystore of DDS Security
// (services/common/keystore.h, CONTRACT.md "Security", docs/security.md).
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/modalab/commands.h"
#include "services/common/keystore.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;
namespace sec = services::security;

void add_security_command(CLI::App& app, CommonFlags&, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "security",
      "the lab keystore for DDS Security: who may read and write the lab's tests.\n"
      "  modalab security init DIR --lab NAME       CAs, signed governance, identities for the "
      "services\n"
      "                                             (ingestd modald synthd reduced servod) and an "
      "operator\n"
      "  modalab security add DIR NAME --role ROLE  a certificate and signed permissions (roles: "
      "acquire,\n"
      "                                             ingest, analysis, operator, viewer; "
      "--partition P confines it)\n"
      "  modalab security revoke DIR NAME           on the CRL every participant reads when it "
      "starts\n"
      "  modalab security list DIR                  names, roles, partitions, expiry\n"
      "Then every binary takes --keystore DIR --identity NAME (env MODALAB_KEYSTORE, "
      "MODALAB_IDENTITY);\n"
      "modalab up --keystore DIR starts each service as its own identity.");
  sub->require_subcommand(1);
  struct Args {
    std::string dir, name, role, protection = "encrypt", lab = "lab";
    std::vector<std::string> partitions;
    int days = 365, add_days = 0;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  auto* init = sub->add_subcommand("init", "make a lab keystore in DIR");
  init->add_option("DIR", a->dir, "keystore folder (created; private keys mode 0600)")->required();
  init->add_option("--lab", a->lab, "the lab's name, O= of every certificate")
      ->capture_default_str();
  init->add_option("--days", a->days, "validity of certificates, permissions and CRL, days")
      ->capture_default_str();
  init->add_option("--protection", a->protection,
                   "topic data and metadata: encrypt (AES-GCM) or sign (GMAC)")
      ->check(CLI::IsMember({"encrypt", "sign"}))
      ->capture_default_str();
  auto* add = sub->add_subcommand("add", "add (or renew) an identity with a role");
  add->add_option("DIR", a->dir, "the keystore")->required();
  add->add_option("NAME", a->name, "identity name (letters, digits, . _ -)")->required();
  add->add_option("--role", a->role, "acquire, ingest, analysis, operator or viewer")
      ->required()
      ->check(CLI::IsMember({"acquire", "ingest", "analysis", "operator", "viewer"}));
  add->add_option("--partition", a->partitions,
                  "allow only these partitions (patterns; repeatable)");
  add->add_option("--days", a->add_days, "validity in days (default the keystore's)");
  auto* revoke =
      sub->add_subcommand("revoke", "revoke an identity (takes effect as each participant starts)");
  revoke->add_option("DIR", a->dir, "the keystore")->required();
  revoke->add_option("NAME", a->name, "identity name")->required();
  auto* list = sub->add_subcommand("list", "the keystore's identities");
  list->add_option("DIR", a->dir, "the keystore")->required();
  list->add_flag("--json", a->json, "one JSON document on stdout");
  fn = [a, init, add, revoke, list] {
    return guarded([&] {
      if (init->parsed()) {
        sec::KeystoreOptions o;
        o.lab = a->lab;
        o.days = a->days;
        o.protection = a->protection;
        sec::init_keystore(a->dir, o);
        std::printf("keystore %s for lab '%s' (%s): identities", a->dir.c_str(), a->lab.c_str(),
                    a->protection.c_str());
        for (const auto& d : sec::default_identities())
          std::printf(" %s (%s)", d.name, sec::to_string(d.role));
        std::printf("\nadd stations and people with: modalab security add %s NAME --role ROLE\n",
                    a->dir.c_str());
      } else if (add->parsed()) {
        sec::add_identity(a->dir, a->name, sec::role_from_string(a->role), a->partitions,
                          a->add_days);
        std::printf("identity %s (%s) added to %s\n", a->name.c_str(), a->role.c_str(),
                    a->dir.c_str());
      } else if (revoke->parsed()) {
        sec::revoke_identity(a->dir, a->name);
        std::printf("identity %s revoked; each participant refuses it from its next start\n",
                    a->name.c_str());
      } else if (list->parsed()) {
        const auto ids = sec::list_identities(a->dir);
        if (a->json) {
          json out = json::array();
          for (const auto& i : ids)
            out.push_back({{"name", i.name},
                           {"role", i.role},
                           {"subject", i.subject},
                           {"partitions", i.partitions},
                           {"not_after", i.not_after},
                           {"revoked", i.revoked},
                           {"expired", i.expired}});
          std::cout << json{{"identities", out}}.dump() << std::endl;
        } else {
          std::printf("%-16s %-9s %-24s %-20s %s\n", "NAME", "ROLE", "PARTITIONS", "EXPIRES (UTC)",
                      "STATE");
          for (const auto& i : ids) {
            std::string parts;
            for (const auto& p : i.partitions) parts += (parts.empty() ? "" : ",") + p;
            std::printf("%-16s %-9s %-24s %-20s %s\n", i.name.c_str(), i.role.c_str(),
                        parts.empty() ? "(all)" : parts.c_str(), i.not_after.c_str(),
                        i.revoked   ? "revoked"
                        : i.expired ? "expired"
                                    : "valid");
          }
        }
      }
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
